"""Compiled CasADi solvers and functions: generated C, built once with the system C compiler and
kept in a cache keyed by the source's hash.

CasADi's SX virtual machine interprets the expression graph; as compiled C the MPC planners'
solves take far less time (docs/decisions/mpc-codegen.md). Compiling the MPC problem takes
about 20 s, so each shared object is cached: a problem already built once (same surrogate,
horizon and options, byte-identical C) is loaded, not compiled.

The cache directory is ``$MPCATTACK_CACHE`` or ``~/.cache/mpcattack``; the compiler ``$CC`` or
``gcc``; the flags ``FLAGS`` (no fast-math: the compiled arithmetic is the virtual machine's).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from mpcattack import progress

FLAGS = ("-O1", "-shared", "-fPIC")


class CodegenError(RuntimeError):
    """No C compiler, or the generated source did not compile."""


def cache_dir() -> Path:
    return Path(os.environ.get("MPCATTACK_CACHE") or Path.home() / ".cache" / "mpcattack")


def _shared_object(generate, stem: str) -> Path:
    """The compiled library of the C source ``stem.c`` that ``generate(file_name)`` writes to
    the working directory (CasADi writes generated code there only)."""
    compiler = os.environ.get("CC", "gcc")
    if shutil.which(compiler) is None:
        raise CodegenError(f"codegen: needs a C compiler on PATH (tried {compiler!r}; set CC)")
    work = Path(tempfile.mkdtemp(prefix="mpcattack-"))
    try:
        name = f"{stem}.c"
        with contextlib.chdir(work):
            generate(name)
        source = (work / name).read_bytes()
        key = hashlib.sha256(
            b"\0".join([source, " ".join(FLAGS).encode(), ca.__version__.encode()])
        ).hexdigest()[:20]
        target = cache_dir() / f"{stem}-{key}.so"
        if target.exists():
            return target
        built = work / f"{stem}.so"
        with progress.bar(1, f"compiling {stem} ({len(source) // 1024} kB of C, once per "
                             "model)") as bar:
            done = subprocess.run([compiler, *FLAGS, name, "-o", built.name, "-lm"], cwd=work,
                                  capture_output=True, text=True)
            bar.update()
        if done.returncode != 0:
            tail = done.stderr.strip().splitlines()[-1:] or ["(no output)"]
            raise CodegenError(f"codegen: {compiler} failed on {name}: {tail[0]}")
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(built, target)  # atomic: a parallel run compiling the same key is harmless
        return target
    finally:
        shutil.rmtree(work, ignore_errors=True)


def compiled_nlpsol(name: str, plugin: str, nlp: dict, options: dict) -> ca.Function:
    """``ca.nlpsol(name, plugin, nlp, options)`` with the NLP's functions (objective,
    constraints and their derivatives) compiled; ``nlp`` holds SX expressions."""
    options = {k: v for k, v in options.items() if k != "expand"}
    symbolic = ca.nlpsol(name, plugin, nlp, options)
    library = _shared_object(
        lambda f: symbolic.generate_dependencies(f, {"with_header": False}), name)
    return ca.nlpsol(name, plugin, str(library), options)


def compiled(function: ca.Function) -> ca.Function:
    """``function`` loaded from compiled C (same inputs, outputs and numbers)."""
    stem = function.name()
    library = _shared_object(lambda f: function.generate(f, {"with_header": False}), stem)
    return ca.external(stem, str(library))
