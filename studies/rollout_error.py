"""Rollout error of saved models, side by side on the same episodes.

``mpcattack learn --json`` reports the rollout error of the model it learns; the model an attack
plans with is often a refined one (``mpcattack refine``). This scores any number of model files
against the true victim on the same held-out episodes (a standing and a moving attacker, as
``mpcattack.rollout`` draws them): the position error of f^ iterated through the planners'
surrogate after 1, 2, 3 and 5 s (median and p90) and the standing attacker's sideways push
after 3 s, predicted against true.

    python studies/rollout_error.py runs/paper-sim/model.npz runs/paper-sim/refined.npz \\
        --scenario paper-sim
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mpcattack.errors import InputError
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.rollout import error_table, rollout_errors
from mpcattack.scenarios import load_scenario
from mpcattack.victims import make_victim


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="+", type=Path, help="model files (.npz) to score")
    p.add_argument("--scenario", default="paper-sim")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="change one field of the scenario (repeatable)")
    p.add_argument("--victim", default=None,
                   help="a registered victim or module:Class (default: the scenario's kind)")
    p.add_argument("--episodes", type=int, default=60, help="episodes of each kind")
    p.add_argument("--seed", type=int, default=0, help="seed of the episodes")
    args = p.parse_args()
    if args.episodes < 1:
        raise SystemExit(f"--episodes: must be an integer >= 1 (got {args.episodes})")
    try:
        sc = load_scenario(args.scenario, args.overrides)
        victim = make_victim(args.victim or sc.victim.kind)
    except InputError as exc:
        raise SystemExit(str(exc)) from None
    models = []
    for path in args.models:
        try:
            models.append(AvoidanceModel.load(path))
        except (OSError, ValueError, KeyError) as exc:
            raise SystemExit(f"models: cannot read {path} as a model file ({exc})") from None
    results = rollout_errors(models, sc, victim, n=args.episodes, seed=args.seed)
    print(error_table([str(path) for path in args.models], results))


if __name__ == "__main__":
    main()
