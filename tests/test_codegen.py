"""Compiled CasADi code: the same numbers as the virtual machine, built once and then cached."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from test_mpc import decision, planner

from mpcattack.model import codegen
from mpcattack.model.codegen import CodegenError, compiled


def _function() -> ca.Function:
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    out = ca.vertcat(ca.exp(-ca.sumsqr(x)) * ca.sin(y[0]), ca.sqrt(x[0] ** 2 + y[1] ** 2 + 1))
    return ca.Function("probe", [x, y], [out, ca.jacobian(out, x)])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPCATTACK_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_compiled_function_equals_the_virtual_machine_bit_for_bit(cache):
    f = _function()
    g = compiled(f)
    rng = np.random.default_rng(0)
    for _ in range(200):
        x, y = rng.normal(size=3), rng.normal(size=2)
        for a, b in zip(f(x, y), g(x, y), strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b))
    assert len(list(cache.glob("probe-*.so"))) == 1


def test_a_cached_build_is_loaded_without_the_compiler(cache, monkeypatch):
    f = _function()
    compiled(f)

    def no_compiler(*args, **kwargs):
        raise AssertionError("the compiler ran although the library was cached")

    monkeypatch.setattr(codegen.subprocess, "run", no_compiler)
    g = compiled(_function())  # rebuilt from scratch: the same C source, the same key
    assert np.array_equal(np.asarray(g([1.0, 2.0, 3.0], [0.5, -1.0])[0]),
                          np.asarray(f([1.0, 2.0, 3.0], [0.5, -1.0])[0]))


def test_a_missing_compiler_is_one_clear_error(cache, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-here")
    with pytest.raises(CodegenError, match=r"codegen: needs a C compiler .*no-such-compiler"):
        compiled(_function())
    assert not cache.exists()


def test_source_that_does_not_compile_is_one_clear_error(cache):
    with pytest.raises(CodegenError, match=r"codegen: .* failed on broken\.c"):
        codegen._shared_object(lambda f: Path(f).write_text("this is not C;\n"), "broken")
    assert not list(cache.glob("*.so"))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mpc-p1", "mpc-p2"])
def test_compiled_mpc_plans_exactly_as_the_interpreted_one(dwa_learning, cache, name):
    """The same decisions, planned through the compiled NLP and start guesses, give the same
    moves, iterations and plans as through CasADi's virtual machine."""
    runs = {}
    for flag in (False, True):
        p = planner(dwa_learning, name, horizon=4, centres=6, codegen=flag)
        moves = [p.attack_move(decision(p, off, step=k))
                 for k, off in enumerate([(1.0, -0.6), (0.9, -0.5), (1.2, -0.8)])]
        runs[flag] = (np.array(moves), list(p.iterations), p._plan)
    assert np.array_equal(runs[True][0], runs[False][0])
    assert runs[True][1] == runs[False][1]
    assert np.array_equal(runs[True][2], runs[False][2])
    assert len(list(cache.glob("mpc-*.so"))) == 1
