"""The ablation study: which runs a value makes, and what its table counts."""

from __future__ import annotations

import json
import math

from mpcattack.study import ablation


def test_planner_option_goes_to_the_planners_that_take_it(tmp_path, monkeypatch):
    made = []

    def fake_learn(scenario, victim, overrides, seed, folder):
        made.append(overrides)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "model.npz").write_bytes(b"m" + repr(overrides).encode())
        return folder / "model.npz"

    def fake_run_cases(calls, jobs, desc, progress):
        for args, _ in calls:
            (_, _, _, _, _, planner, trap, seed, folder, _, options, overrides) = args
            path = ablation.run_file(folder, planner, trap, seed)
            path.write_text(json.dumps({"planner": planner, "trap": list(trap), "seed": seed,
                                        "options": options, "overrides": list(overrides),
                                        "success": True, "path_ratio": 1.0,
                                        "active_ratio": 0.5}))

    monkeypatch.setattr(ablation, "learn_variant", fake_learn)
    monkeypatch.setattr(ablation, "run_cases", fake_run_cases)
    study = ablation.ABLATIONS["horizon"]
    runs = ablation.run(study, "paper-sim", "dwa", ["sampling-shortest", "mpc-p1"],
                        [(5.0, 12.0)], [0, 1], tmp_path)
    assert made == [()]  # a planner ablation attacks with the base model only
    assert set(runs) == set(study.values)
    for value, rs in runs.items():
        assert len(rs) == 4  # 2 planners x 1 trap x 2 seeds
        for r in rs:
            expected = {"horizon": value} if r["planner"] == "mpc-p1" else {}
            assert r["options"] == expected and r["overrides"] == []
    noise = ablation.ABLATIONS["noise"]
    made.clear()
    runs = ablation.run(noise, "paper-sim", "dwa", ["sampling-shortest"], [(5.0, 12.0)], [0],
                        tmp_path / "n")
    assert made == [(), *((f"sensor.noise_sigma={v}",) for v in noise.values)]
    assert [rs[0]["overrides"] for rs in runs.values()] == [
        [f"sensor.noise_sigma={v}"] for v in noise.values]


def test_summary_counts_and_intervals():
    study = ablation.ABLATIONS["noise"]
    runs = {0.02: [{"planner": "mpc-p1", "trap": [5.0, 12.0], "success": s, "path_ratio": pr,
                    "active_ratio": None} for s, pr in ((True, 1.1), (True, 1.3), (False, None),
                                                        (True, 1.2))]}
    line = ablation.summary(study, runs).splitlines()[2]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[:4] == ["0.02", "mpc-p1", "(5,12)", "3/4"]
    z, p, n = 1.959963984540054, 0.75, 4  # Wilson's interval by its closed form
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert cells[4] == f"{centre - half:.2f}-{centre + half:.2f}"
    assert cells[5].startswith("1.2 (") and cells[6] == "—"
