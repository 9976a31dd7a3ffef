"""Every model file and every JSON result records what computed it (``mpcattack.provenance``):
package versions, the BLAS library, its kernel and threads, and the variables that change them."""

from __future__ import annotations

import json

import numpy as np
from cli_checks import check_provenance

from mpcattack.cli import main
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.provenance import provenance, summary


def test_provenance_is_threadpoolctls_view_and_the_environment(monkeypatch):
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Haswell")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    record = provenance()
    check_provenance(record)
    assert record["environment"]["OPENBLAS_CORETYPE"] == "Haswell"
    assert "OMP_NUM_THREADS" not in record["environment"]
    json.dumps(record)  # plain JSON
    line = summary(record)
    assert f"numpy {np.__version__}" in line and record["blas"][0]["architecture"] in line


def test_a_model_file_carries_the_provenance_of_its_fit(tmp_path):
    rng = np.random.default_rng(0)
    q_in = rng.uniform(-1.0, 1.0, (30, 6))
    q_out = np.column_stack([0.05 + 0.01 * q_in[:, 1], 0.1 * np.sin(q_in[:, 5])])
    model = AvoidanceModel(param_grid={"C": [1.0], "epsilon": [0.05], "gamma": [0.1]})
    model.fit(q_in, q_out)
    check_provenance(model.provenance_)
    path = model.save(tmp_path / "m.npz")
    with np.load(path) as data:
        meta = json.loads(str(data["metadata"]))
    check_provenance(meta["provenance"])  # in the file itself, under its checksum
    assert AvoidanceModel.load(path).provenance_ == model.provenance_
    assert model.compress(3).provenance_ == model.provenance_


def test_learning_results_carry_provenance(dwa_learning):
    check_provenance(dwa_learning.metrics["provenance"])
    check_provenance(dwa_learning.model.provenance_)
    check_provenance(dwa_learning.trajectory.meta["provenance"])


def test_simulate_json_and_trajectory_carry_provenance(tmp_path, capsys):
    assert main(["simulate", "paper-sim", "--json", "--out", str(tmp_path / "run")]) == 0
    result = json.loads(capsys.readouterr().out)
    check_provenance(result["provenance"])
    from mpcattack.world.trajectory import Trajectory

    check_provenance(Trajectory.load(result["trajectory"]).meta["provenance"])


def test_plain_output_summarises_provenance(tmp_path, capsys):
    assert main(["simulate", "paper-sim", "--out", str(tmp_path / "run")]) == 0
    (line,) = [s for s in capsys.readouterr().out.splitlines() if s.startswith("provenance")]
    assert f"numpy {np.__version__}" in line and "(all of it in --json)" in line
