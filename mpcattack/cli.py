"""``mpcattack`` command line: scenarios, simulate, learn, refine, attack.

Bad input prints one line ``mpcattack: error: <field>: <problem>`` to stderr and exits 2, before
any work starts: every option, the model file and every output path are checked first. A file
that cannot be written after the work prints ``mpcattack: failed: ...`` and exits 1, with what
was computed printed (attack) or kept on disk (learn's model, refine's episodes).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

from mpcattack import progress
from mpcattack.errors import InputError, LearningFailed
from mpcattack.provenance import provenance, summary

if TYPE_CHECKING:  # the commands import what they run when they run
    from mpcattack.protocols import Knowledge
    from mpcattack.scenarios.model import Scenario
    from mpcattack.world.trajectory import Trajectory


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        raise InputError(f"{self.prog.split()[-1]}: {message}")


def _at_least(kind: type, minimum: float):
    """argparse type: a finite ``kind`` (int or float) >= ``minimum``, with a one-line error."""
    what = f"{'an integer' if kind is int else 'a finite number'} >= {minimum:g}"

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what} (got {text!r})") from None
        if not value >= minimum or value == float("inf"):
            raise argparse.ArgumentTypeError(f"must be {what} (got {text})")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


def _print(result: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result, indent=2))
    else:
        width = max(len(k) for k in result)
        for key, value in result.items():
            if key == "provenance":
                print(f"{key:<{width}}  {summary(value)} (all of it in --json)")
            elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
                print(key)  # a list of records (refine's episodes, rounds): one line each
                for row in value:
                    print("  " + ", ".join(f"{k} {_short(v)}" for k, v in row.items()))
            else:
                print(f"{key:<{width}}  {'—' if value is None else value}")


def _short(value):
    if value is None:
        return "—"
    return f"{value:.4g}" if isinstance(value, float) else value


def check_output(field: str, path: str | Path, folder: bool = False) -> Path:
    """``path`` as an output the command can write, or InputError naming ``field``.

    ``folder``: a folder for several files (made when missing), else one file (its folder made
    when missing). The nearest existing folder on the way must take a new file; that is tried
    with a temporary file, which also answers for root, ACLs and read-only mounts. Nothing is
    created, so a refused command leaves no trace.
    """
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        raise InputError(f"{field}: must be a folder, and {path} is a file")
    if not folder and path.is_dir():
        raise InputError(f"{field}: must be a file, and {path} is a folder")
    existing = path if folder else path.parent
    while not os.path.exists(existing):
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{field}: cannot make {path}: {existing} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
        if not folder and path.exists():
            path.open("ab").close()  # an existing file: may it be replaced?
    except OSError as exc:
        where = path if not folder and path.exists() else existing
        raise InputError(f"{field}: cannot write {path}: {where}: {exc.strerror}") from None
    return path


def _warn(message: str | None) -> None:
    """One stderr line ``mpcattack: warning: ...`` (a run that starts, but cannot succeed)."""
    if message:
        print(f"mpcattack: warning: {message}", file=sys.stderr)


def cmd_scenarios(args: argparse.Namespace) -> dict:
    from mpcattack.scenarios import list_presets

    presets = list_presets()
    if args.json:
        return presets
    for name, description in presets.items():
        print(f"{name:<20} {description}")
    return {}


def cmd_simulate(args: argparse.Namespace) -> dict:
    from mpcattack.metrics import simulate_metrics
    from mpcattack.plotting import plot_run
    from mpcattack.scenarios import load_scenario, sensing
    from mpcattack.victims import make_victim
    from mpcattack.world.simulator import Simulator

    scenario = load_scenario(args.scenario, args.overrides)
    spec = args.victim or scenario.victim.kind
    victim = make_victim(spec)
    scenario = sensing(scenario, victim.kinematics)
    out = check_output("--out", args.out or f"runs/simulate-{scenario.name}-{Path(spec).name}"
                                            f"-s{args.seed}", folder=True)
    traj = Simulator(scenario, victim, seed=args.seed).run()
    traj.meta["victim"] = spec
    result = {"scenario": scenario.name, "scenario_overrides": list(scenario.overrides),
              "victim": spec, "seed": args.seed}
    result.update(simulate_metrics(traj, scenario))
    result["trajectory"] = str(traj.save(out / "trajectory.npz"))
    plot_run(traj, scenario, out / "run.png")
    result["figure"] = str(out / "run.png")
    return {**result, "provenance": provenance()}


def cmd_learn(args: argparse.Namespace) -> dict:
    from mpcattack.experiment import excitation_path, oracle_path
    from mpcattack.learning.runner import learn
    from mpcattack.plotting import plot_run
    from mpcattack.rollout import with_rollout_error
    from mpcattack.scenarios import load_scenario, sensing
    from mpcattack.victims import make_victim

    scenario = load_scenario(args.scenario, args.overrides)
    spec = args.victim or scenario.victim.kind
    scenario = sensing(scenario, make_victim(spec).kinematics)
    out = check_output("--out", args.out)
    figure = out.with_name(out.stem + "-excitation.png")
    for path in (excitation_path(out), oracle_path(out), figure):
        check_output("--out", path)
    result = learn(scenario, make_victim(spec), n_samples=args.samples, sigma=args.sigma,
                   seed=args.seed, progress=not args.json,
                   checkpoint=excitation_path(out), n_jobs=args.jobs)
    model_path = result.model.save(out)  # saved first: the rollout error below takes a while
    oracle_file = result.oracle_model.save(oracle_path(out))
    result.trajectory.meta["victim"] = spec
    plot_run(result.trajectory, scenario, figure, title=f"{scenario.name}: Algorithm 1 vs {spec}")
    metrics = with_rollout_error(result.metrics, result.model, result.oracle_model, scenario,
                                 make_victim(spec), seed=args.seed)
    return {"scenario": scenario.name, "scenario_overrides": list(scenario.overrides),
            "victim": spec, "seed": args.seed, **metrics,
            "model": str(model_path), "oracle_model": str(oracle_file), "figure": str(figure)}


def cmd_refine(args: argparse.Namespace) -> dict:
    from mpcattack.experiment import excitation_path, parse_traps, theorem2_warning
    from mpcattack.learning.dataset import build_dataset
    from mpcattack.learning.excitation import ExcitationLog
    from mpcattack.model.avoidance import AvoidanceModel
    from mpcattack.refinement import refine
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim
    from mpcattack.world.trajectory import Trajectory

    scenario = load_scenario(args.scenario, args.overrides)
    options = _planner_options(args)
    spec = args.victim or scenario.victim.kind
    victim = make_victim(spec)
    traps = parse_traps(args.traps, scenario)
    model = AvoidanceModel.load(args.model)
    record = excitation_path(args.model)
    if not record.is_file():
        raise InputError(f"--model: no excitation record {record} next to it (refine needs the "
                         "data J of a model made by mpcattack learn)")
    traj = Trajectory.load(record)
    data = build_dataset(traj, ExcitationLog.from_dict(traj.meta["excitation_log"]), scenario,
                         model.kinematics)
    if len(data.q_in) != model.info.get("n_samples"):
        raise InputError(f"--model: its excitation record gives {len(data.q_in)} samples, the "
                         f"model was fitted on {model.info.get('n_samples')} (another scenario?)")
    out = check_output("--out", args.out)
    checkpoint = check_output("--out", out.with_name(out.stem + "-episodes.npz"))
    for trap in traps:
        _warn(theorem2_warning(trap, scenario, victim.kinematics, "--traps"))
    result = refine(model, data.q_in, data.q_out, scenario, victim, args.planner,
                    traps, episodes=args.episodes, rounds=args.rounds,
                    seed=args.seed, planner_options=options,
                    progress=not args.json, checkpoint=checkpoint,
                    n_jobs=args.jobs, episode_budget=args.episode_budget,
                    sample_budget=args.sample_budget)
    path = result.model.save(out)
    return {"scenario": scenario.name, "scenario_overrides": list(scenario.overrides),
            "victim": spec, "planner": args.planner,
            "base_model": str(args.model), "base_samples": len(data.q_in),
            "episodes": result.episodes, "rounds": result.rounds, "model": str(path),
            "provenance": provenance()}


ATTACK_FILES = ("trajectory.npz", "metrics.json", "table.md", "attack.png")


def cmd_attack(args: argparse.Namespace) -> dict:
    from mpcattack.experiment import (
        knowledge_from,
        oracle_path,
        parse_trap,
        run_attack,
        theorem2_warning,
    )
    from mpcattack.model.avoidance import AvoidanceModel
    from mpcattack.scenarios import load_scenario, sensing
    from mpcattack.victims import make_victim

    scenario = load_scenario(args.scenario, args.overrides)
    trap = parse_trap(args.trap, scenario)
    options = _planner_options(args)
    spec = args.victim or scenario.victim.kind
    victim = make_victim(spec)
    scenario = sensing(scenario, victim.kinematics)
    if args.model is None and not args.learn:
        raise InputError("--model: give a model file or --learn")

    def knowledge_of(model_path: Path) -> tuple[Path, Knowledge]:
        if args.oracle:
            model_path = oracle_path(model_path)
            if not model_path.is_file():
                raise InputError(f"--oracle: no oracle model {model_path} next to the model")
        model = AvoidanceModel.load(model_path)
        true_victim = make_victim(spec) if args.predictor == "true" else None
        return model_path, knowledge_from(model, scenario,
                                          oracle=args.oracle or true_victim is not None,
                                          victim=true_victim)

    if not args.learn:
        model_path, knowledge = knowledge_of(Path(args.model))
    out = check_output("--out", args.out or f"runs/attack-{scenario.name}-{Path(spec).name}-"
                                            f"{args.planner}-s{args.seed}", folder=True)
    for name in ATTACK_FILES:
        check_output("--out", out / name)
    _warn(theorem2_warning(trap, scenario, victim.kinematics))
    if args.learn:
        cmd_learn(argparse.Namespace(scenario=args.scenario, overrides=args.overrides,
                                     victim=spec, samples=None,
                                     sigma=None, seed=args.seed, out=str(out / "model.npz"),
                                     jobs=1, json=True))
        model_path, knowledge = knowledge_of(out / "model.npz")
    result = run_attack(scenario, victim, args.planner, knowledge, trap, seed=args.seed,
                        planner_options=options)
    result.trajectory.meta.update(victim=spec, planner_options=options)
    metrics = {**result.metrics, "scenario_overrides": list(scenario.overrides),
               "victim": spec, "planner_options": options, "model": str(model_path),
               "trajectory": str(out / "trajectory.npz"), "figure": str(out / "attack.png")}
    try:
        _save_attack(result.trajectory, metrics, scenario, out)
    except OSError:
        _print(metrics, args.json)  # the run's numbers outlive a file that could not be written
        raise
    return metrics


def _save_attack(traj: Trajectory, metrics: dict, scenario: Scenario, out: Path) -> None:
    """The run's files, the figure last: the trajectory and the metrics are on disk even if
    drawing fails."""
    from mpcattack.files import atomic_write_text
    from mpcattack.plotting import plot_attack
    from mpcattack.report import attack_table

    traj.save(out / "trajectory.npz")
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2))
    atomic_write_text(out / "table.md", attack_table(metrics, scenario))
    plot_attack(traj, scenario, metrics, out / "attack.png")


def _planner_options(args: argparse.Namespace) -> dict:
    """Options the chosen planner (or each of ``refine``'s planners) takes from the command
    line (only those given), checked on every one of them before any work starts."""
    from mpcattack.experiment import parse_planner_options
    from mpcattack.registry import make_planner

    given = {"solver": args.solver, "horizon": args.horizon, "lead": args.lead,
             "codegen": False if args.no_codegen else None}
    flags = {k: v for k, v in given.items() if v is not None}
    options = parse_planner_options(args.planner_option)
    twice = sorted(set(flags) & set(options))
    if twice:
        raise InputError(f"--planner-option {twice[0]}: also given as its own flag")
    for name in [args.planner] if isinstance(args.planner, str) else args.planner:
        try:  # an unknown or bad --planner-option fails here, named as the user gave it
            make_planner(name, (0.0, 0.0), **options)
        except InputError as exc:
            raise InputError(f"--planner-option {str(exc).lstrip('-')}") from None
        make_planner(name, (0.0, 0.0), **options, **flags)  # and a bad flag under its own name
    return {**options, **flags}


def _scenario_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="preset name or path to a scenario TOML file")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="change one field of the scenario file (repeatable), e.g. "
                        "victim.obstacle_memory=1.0 or victim.dwa.heading_weight=0.2")


def _attack_options(p: argparse.ArgumentParser) -> None:
    """The planner options ``attack`` and ``refine`` take (see :func:`_planner_options`)."""
    p.add_argument("--lead", type=_at_least(float, 0.0),
                   help="start the attack up to this far before the entry point p_e along "
                        "T_g, less where the attacker could not be waiting in time (scenario "
                        "length unit; default 0: Algorithm 2's entry point)")
    p.add_argument("--horizon", type=_at_least(int, 1), help="MPC horizon N (mpc-*, scp-p1)")
    p.add_argument("--solver", help="MPC solver: fatrop (default), ipopt, sqp (mpc-*)")
    p.add_argument("--no-codegen", action="store_true",
                   help="solve in CasADi's interpreter, not through the NLP compiled to C with "
                        "gcc (built once per model, then cached) (mpc-*)")
    p.add_argument("--planner-option", action="append", default=[], metavar="KEY=VALUE",
                   help="any other option of the planner (repeatable), e.g. centres=30 or "
                        "idle_rule=alternate; values are read as JSON")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mpcattack", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"mpcattack {version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    from mpcattack.registry import victim_names

    victim_help = (f"{', '.join(victim_names())} or module:Class (default: the scenario's "
                   "kind)")

    p = sub.add_parser("scenarios", help="list the shipped scenario presets")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("simulate", help="run the victim with the attacker idle")
    _scenario_arguments(p)
    p.add_argument("--victim", help=victim_help)
    p.add_argument("--seed", type=_at_least(int, 0), default=0, help="random seed (sensor noise)")
    p.add_argument("--out", help="output folder for trajectory.npz and run.png")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("learn", help="Algorithm 1: infer D, alpha, the goal and learn f^ (SVR)")
    _scenario_arguments(p)
    p.add_argument("--victim", help=victim_help)
    p.add_argument("--samples", type=_at_least(int, 10),
                   help="excitation samples k_max (default: the scenario's learning.n_samples)")
    p.add_argument("--sigma", type=_at_least(float, 0.0),
                   help="sensor noise per axis (default: the scenario's)")
    p.add_argument("--seed", type=_at_least(int, 0), default=0, help="random seed")
    p.add_argument("--jobs", type=_at_least(int, 1), default=1,
                   help="processes for the cross-validated model selections (default 1)")
    p.add_argument("--out", required=True, help="model file to write (.npz)")
    p.add_argument("--json", action="store_true", help="print the learning metrics as JSON")
    p.set_defaults(func=cmd_learn)

    from mpcattack.refinement import EPISODE_BUDGET, SAMPLE_BUDGET
    from mpcattack.registry import planner_names

    planners = planner_names()

    p = sub.add_parser("refine", help="attack episodes with a learned model, then refit f^ on "
                                      "J plus their samples (beyond the paper)")
    _scenario_arguments(p)
    p.add_argument("--model", required=True,
                   help="model file from mpcattack learn (its -excitation.npz beside it)")
    p.add_argument("--planner", required=True, choices=planners, metavar="NAME", nargs="+",
                   help=f"the episodes' planner, one of {', '.join(planners)}; several: "
                        "--episodes by each of them per trap")
    p.add_argument("--victim", help=victim_help)
    p.add_argument("--traps", default="all",
                   help="'all' (the scenario's traps) or X,Y [X,Y ...]")
    p.add_argument("--episodes", type=_at_least(int, 1), default=2,
                   help="episodes per trap and round (default 2)")
    p.add_argument("--rounds", type=_at_least(int, 1), default=1,
                   help="refits, each after its round of episodes (default 1)")
    p.add_argument("--seed", type=_at_least(int, 0), default=1000,
                   help="seed of the first episode of a round (default 1000, apart from the "
                        "studies' evaluation seeds)")
    p.add_argument("--jobs", type=_at_least(int, 1), default=1,
                   help="processes for each refit's cross-validated grid search (default 1)")
    p.add_argument("--episode-budget", type=_at_least(int, 1), default=EPISODE_BUDGET,
                   help="at most this many samples from one episode, thinned evenly in time "
                        f"(default {EPISODE_BUDGET})")
    p.add_argument("--sample-budget", type=_at_least(int, 1), default=SAMPLE_BUDGET,
                   help="at most this many samples in a refit, J included (default "
                        f"{SAMPLE_BUDGET})")
    _attack_options(p)
    p.add_argument("--out", required=True, help="refined model file to write (.npz)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=cmd_refine)

    p = sub.add_parser("attack", help="drive the victim into a trap with a planner")
    _scenario_arguments(p)
    p.add_argument("--planner", required=True, choices=planners, metavar="NAME",
                   help=f"one of {', '.join(planners)}")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--model", help="learned model file (.npz) from mpcattack learn")
    src.add_argument("--learn", action="store_true", help="run Algorithm 1 first")
    p.add_argument("--victim", help=victim_help)
    p.add_argument("--trap", help="X,Y (default: the scenario's first trap)")
    p.add_argument("--oracle", action="store_true",
                   help="hand the planner the true D, alpha, goal and the ground-truth model "
                        "(labelled oracle model)")
    p.add_argument("--predictor", choices=["learned", "true"], default="learned",
                   help="what the planner predicts the victim with: f^ (default), or a copy "
                        "of the true victim with the true D, alpha and goal (the oracle "
                        "reference, labelled oracle)")
    p.add_argument("--seed", type=_at_least(int, 0), default=0, help="random seed")
    _attack_options(p)
    p.add_argument("--out", help="output folder (trajectory.npz, attack.png, metrics.json)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.set_defaults(func=cmd_attack)
    return parser


def join_coordinates(argv: list[str]) -> list[str]:
    """``--trap -10,15`` -> ``--trap=-10,15`` and ``--traps 5,12 -10,15`` -> ``--traps=5,12
    -10,15`` (every token up to the next ``--option``, as one): argparse would read ``-10,15``
    as an option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        i += 1
        if arg == "--trap" and i < len(argv) and argv[i].startswith("-"):
            out.append(f"--trap={argv[i]}")
            i += 1
        elif arg == "--traps":
            values = []
            while i < len(argv) and not argv[i].startswith("--"):
                values.append(argv[i])
                i += 1
            out.append("--traps=" + " ".join(values))
        else:
            out.append(arg)
    return out


def version() -> str:
    """The installed package's version (``importlib.metadata``)."""
    try:
        return metadata.version("mpcattack")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(join_coordinates(sys.argv[1:] if argv is None
                                                           else list(argv)))
        progress.enable(not getattr(args, "json", False))
        result = args.func(args)
    except SystemExit as exc:  # --help and --version have printed what they print
        return int(exc.code or 0)
    except InputError as exc:
        print(f"mpcattack: error: {exc}", file=sys.stderr)
        return 2
    except LearningFailed as exc:
        print(f"mpcattack: failed: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        if exc.filename is None:
            raise
        print(f"mpcattack: failed: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mpcattack: interrupted", file=sys.stderr)
        return 130
    if result:
        _print(result, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
