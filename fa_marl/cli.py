"""The ``fa-marl`` command line.

Subcommands: ``demo`` (one heuristic episode, in a window or to a GIF), ``eval`` (a policy on
an evaluation suite, writing a run folder), ``suite`` (describe a suite), ``show`` (print the
tables of run folders), ``bench`` (environment and planner throughput, from
``fa_marl.benchmark``). More subcommands come from the modules in ``SUBCOMMAND_MODULES``: each
exposes ``register(subparsers)``, which adds its parsers and sets ``func`` (``func(args) ->
int``, the exit status) with ``set_defaults``. A listed module that does not exist (yet) is
skipped; any other import error is raised.

Exit status: 0 on success, 1 when a command fails (bad run folder, missing module), 2 for
usage errors (unknown policy or suite, bad arguments).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from pathlib import Path

from fa_marl import cli_args
from fa_marl.cli_args import add_backend_options, nonnegative_int, positive_int

SUBCOMMAND_MODULES = (
    "fa_marl.hinn.cli",
    "fa_marl.algos.td3.cli",
    "fa_marl.algos.world_model.cli",
    "fa_marl.algos.adversary.cli",
)
"""Modules that add subcommands through ``register(subparsers)``."""


class CommandError(Exception):
    """A failure to report as ``fa-marl: error: ...`` with an exit status."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status


# -- shared options: who plays, under which conditions ------------------------------------
def _pairs(pairs: list[str], flag: str) -> dict:
    """``KEY=VALUE`` strings to a dict; values parsed as JSON when possible, else strings."""
    from fa_marl.config import ConfigError, parse_override

    out = {}
    for pair in pairs:
        try:
            key, value = parse_override(pair)
        except ConfigError:
            raise CommandError(f"{flag} expects KEY=VALUE, got {pair!r}", 2) from None
        out[key] = value
    return out


def _setup(args, policy: str | None = None):
    """The ``Setup`` the options describe, checked: bad names, arguments or overrides are
    usage errors (exit 2); a policy that cannot be built (missing or corrupt checkpoint)
    exits 1. Nothing is run or written before this passes."""
    from fa_marl.algos.registry import PolicyArgumentError
    from fa_marl.common.manifest import ManifestError
    from fa_marl.config import ConfigError
    from fa_marl.evaluation.runner import Setup

    policy = policy or args.policy
    setup = Setup(
        policy,
        policy_kwargs=_pairs(getattr(args, "policy_arg", []), "--policy-arg"),
        person=args.person,
        person_kwargs=_pairs(args.person_arg, "--person-arg"),
        env_overrides=_pairs(args.env, "--env"),
    )
    try:
        config = setup.config()
    except KeyError as err:
        raise CommandError(err.args[0], 2) from None
    except ConfigError as err:
        raise CommandError(f"--env: {err}", 2) from None
    for side, label, build in (
        ("policy", setup.policy_label, setup.make_policy),
        ("person policy", setup.person_label, setup.make_person),
    ):
        try:
            build(config)
        except KeyError as err:
            raise CommandError(err.args[0], 2) from None
        except (PolicyArgumentError, TypeError, ValueError) as err:
            raise CommandError(f"{side} {label!r} rejected its arguments: {err}", 2) from None
        except (ManifestError, RuntimeError, OSError) as err:  # e.g. a missing checkpoint
            raise CommandError(f"{side} {label!r} could not be built: {err}", 1) from None
    return setup


def _help_policy(args) -> bool:
    """``--help-policy``/``--help-person``: print the class's arguments; True if printed."""
    from fa_marl.algos.people import person_class
    from fa_marl.algos.policies import policy_class
    from fa_marl.algos.registry import describe_arguments

    for flag, resolve, name in (
        ("help_policy", policy_class, getattr(args, "policy", None)),
        ("help_person", person_class, args.person),
    ):
        if getattr(args, flag, False):
            try:
                print(describe_arguments(resolve(name)))
            except KeyError as err:
                raise CommandError(err.args[0], 2) from None
            return True
    return False


def _add_setup_options(parser, policy: bool = True) -> None:
    if policy:
        parser.add_argument(
            "--policy-arg",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="keyword argument for the robot policy (repeatable; VALUE parsed as JSON), "
            "e.g. --policy-arg lookahead=0.3 for the oracle; see --help-policy",
        )
        parser.add_argument(
            "--help-policy", action="store_true", help="list the policy's arguments and exit"
        )
    parser.add_argument(
        "--person",
        default="scripted",
        help="person policy walking human_0: a registered name or MODULE:CLASS (default: scripted)",
    )
    parser.add_argument(
        "--person-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="keyword argument for the person policy (repeatable); see --help-person",
    )
    parser.add_argument(
        "--help-person", action="store_true", help="list the person policy's arguments and exit"
    )
    parser.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env config override applied to every episode (repeatable; dotted names), e.g. "
        "--env scenario.person_speed=0.6 --env lidar_rays=128; --env scenario.n_obstacles=14 "
        "replaces every episode's density. The run is labelled with its overrides and never "
        "presented as comparable with the plain suite",
    )


# -- demo -----------------------------------------------------------------------------------
def has_display() -> bool:
    """True when a window can be shown: an X11 or Wayland display and no dummy SDL driver."""
    if os.environ.get("SDL_VIDEODRIVER", "").lower() in ("dummy", "offscreen"):
        return False
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_demo(args) -> int:
    from fa_marl.envs import FollowAheadEnv
    from fa_marl.evaluation.episodes import run_episode
    from fa_marl.evaluation.suite import EpisodeSpec
    from fa_marl.evaluation.tables import episode_table

    if _help_policy(args):
        return 0
    setup = _setup(args)
    spec = EpisodeSpec(0, args.route, args.placement, args.density, args.seed)
    config, scenario = setup.episode_config(spec)
    policy, person = setup.make_policy(config), setup.make_person(config)
    window = has_display() and not args.no_window
    print(
        f"demo: {setup.policy_label} on a {spec.route_type} route, robot starting "
        f"{spec.start_placement}, {scenario.n_obstacles} obstacles, seed {spec.seed}"
        + (f", person {setup.person_label}" if setup.person_label != "scripted" else "")
        + (f", env {setup.env_overrides}" if setup.env_overrides else "")
    )
    options = {"policy": setup.policy_label, "seed": spec.seed}
    candidates = getattr(policy, "render_candidates", None)  # a planner's goals (mcts)

    def annotate(env) -> None:
        if candidates is not None and candidates() is not None:
            env.annotations["goal_candidates"] = candidates()

    if window:
        env = FollowAheadEnv(config, render_mode="human", render_options=options)
        try:
            result = run_episode(env, policy, scenario, spec, person, on_step=annotate)
        finally:
            env.close()
    else:
        from fa_marl.envs.video import VideoWriter

        out = Path(args.out)
        # lidar rays change most pixels of every frame: without them GIFs are ~7x smaller
        options["show_lidar"] = {"none": False, "hits": "hits", "rays": True}[args.lidar]
        env = FollowAheadEnv(config, render_mode="rgb_array", render_options=options)
        try:
            with VideoWriter(out, fps=args.fps, frame_skip=args.frame_skip) as video:
                result = run_episode(
                    env,
                    policy,
                    scenario,
                    spec,
                    person,
                    on_step=lambda e: (annotate(e), video.append(e.render())),
                )
        except (ValueError, RuntimeError) as err:
            raise CommandError(f"demo to {out} failed: {err}") from None
        finally:
            env.close()
        print(f"no window (no display, or --no-window): wrote {out}")
    print()
    print(episode_table(result.metrics, result.end_reason))
    return 0


# -- eval, compare ---------------------------------------------------------------------------
def _resolve_suite(name: str, seed: int | None = None):
    from fa_marl.evaluation.suite import get_suite

    try:
        suite = get_suite(name)
    except KeyError as err:
        raise CommandError(err.args[0], 2) from None
    return suite if seed is None else suite.reseeded(seed)


def _fresh_folder(path: Path) -> None:
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise CommandError(f"run folder {path} already exists and is not empty", 1)


def _evaluate(setup, suite, args) -> list:
    """``evaluate`` with the run options (workers, progress, backend); its errors exit 1."""
    from fa_marl.evaluation.runner import evaluate

    try:
        return evaluate(
            setup,
            suite,
            workers=args.workers,
            progress=not args.no_progress,
            backend=args.backend,
            ray_address=args.ray_address,
        )
    except RuntimeError as err:  # e.g. the source changed under a running evaluation
        raise CommandError(str(err), 1) from None


def _run_eval(setup, suite, out: Path, args) -> tuple[dict, list]:
    """Evaluate ``setup`` on ``suite`` and write the run folder ``out``."""
    from fa_marl.evaluation.run_folder import write_run

    start = time.perf_counter()
    results = _evaluate(setup, suite, args)
    wall = time.perf_counter() - start
    try:
        summary = write_run(
            out,
            results,
            setup,
            suite,
            extra_config={
                "workers": args.workers,
                "backend": args.backend,
                "wall_time_s": round(wall, 2),
            },
            plots=not args.no_plots,
        )
    except FileExistsError as err:
        raise CommandError(str(err), 1) from None
    steps = sum(r.trace.length for r in results)
    print(
        f"{len(results)} episodes, {steps} steps in {wall:.1f} s with {args.workers} "
        f"worker(s) ({args.backend}); run folder: {out}"
    )
    return summary, results


def cmd_eval(args) -> int:
    from fa_marl.evaluation.tables import summary_table

    if _help_policy(args):
        return 0
    suite = _resolve_suite(args.suite, args.seed)
    setup = _setup(args)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = Path(
        args.out or Path("runs") / f"{setup.policy_label.replace(':', '.')}-{suite.name}-{stamp}"
    )
    _fresh_folder(out)
    summary, _ = _run_eval(setup, suite, out, args)
    print()
    print(summary_table(summary))
    return 0


def cmd_plausibility(args) -> int:
    """The person policy's plausibility report beside the scripted person's (same robot,
    same suite; episodes run on when the robot is lost, so completion is the person's)."""
    import dataclasses

    from fa_marl.algos.adversary.plausibility import plausibility_report, walked_episodes
    from fa_marl.common.files import atomic_write_json

    if _help_policy(args):
        return 0
    suite = _resolve_suite(args.suite, args.seed)
    setup = _setup(args)
    overrides = {"terminate_on_lost": False, **setup.env_overrides}
    people = {"scripted": dataclasses.replace(setup, person="scripted", person_kwargs={})}
    if setup.person_label != "scripted":
        people[setup.person_label] = setup
    reports = {}
    for label, who in people.items():
        who = dataclasses.replace(who, env_overrides=overrides)
        results = _evaluate(who, suite, args)
        reports[label] = plausibility_report(walked_episodes(results, who.config().dt))
        reports[label]["robot_front_zone_frac"] = float(
            sum(r.metrics["front_zone_frac"] for r in results) / len(results)
        )
    keys = list(next(iter(reports.values())))
    print(f"plausibility on {suite.name}, robot {setup.policy_label} (terminate_on_lost off)")
    print("| measure | " + " | ".join(reports) + " |")
    print("|---|" + "---:|" * len(reports))
    for key in keys:
        print(f"| {key} | " + " | ".join(f"{r[key]:.3f}" for r in reports.values()) + " |")
    if args.json:
        atomic_write_json(Path(args.json), {"suite": suite.name, "reports": reports})
        print(f"wrote {args.json}")
    return 0


def cmd_compare(args) -> int:
    """Every available policy (or ``--policies``) on one suite: run folders, one table."""
    from fa_marl.algos.policies import policy_class, policy_names
    from fa_marl.common.files import atomic_write_json, atomic_write_text
    from fa_marl.evaluation.run_folder import RunFolderError, load_run
    from fa_marl.evaluation.tables import comparison_table, route_table

    suite = _resolve_suite(args.suite, args.seed)
    names = args.policies.split(",") if args.policies else policy_names()
    out = Path(args.out or Path("runs") / f"compare-{suite.name}")
    runs, skipped = [], []
    for name in names:
        try:
            cls = policy_class(name)
        except KeyError as err:
            raise CommandError(err.args[0], 2) from None
        available, why = cls.available() if hasattr(cls, "available") else (True, "")
        if not available:
            skipped.append(f"{name} ({why})")
            continue
        folder = out / name.replace(":", ".")
        setup = _setup(args, name)
        if (folder / "summary.json").is_file():  # run folders appear complete or not at all
            try:
                summary = load_run(folder)["summary"]
            except RunFolderError as err:
                raise CommandError(str(err), 1) from None
            if summary.get("suite") != _label_of(setup, suite):
                raise CommandError(
                    f"{folder} holds a run on {summary.get('suite')!r}, not on "
                    f"{_label_of(setup, suite)!r}: choose another --out",
                    1,
                )
            differences = _setup_differences(folder, setup, suite)
            if differences:
                raise CommandError(
                    f"{folder} holds a run of another setup ({'; '.join(differences)}): "
                    "choose another --out, or remove the folder to run it again",
                    1,
                )
            print(f"{name}: reusing {folder}")
        else:
            _fresh_folder(folder)
            summary, _ = _run_eval(setup, suite, folder, args)
        runs.append((name, summary))
    if not runs:
        raise CommandError("no policy to compare (all skipped: " + ", ".join(skipped) + ")", 1)
    labels = [name for name, _ in runs]
    summaries = [summary for _, summary in runs]
    text = comparison_table(summaries, labels)
    text += "\n\nFront-zone fraction by route type:\n\n"
    text += route_table(summaries, labels, "front_zone_frac")
    if skipped:
        text += "\n\nSkipped (not available): " + ", ".join(skipped)
    print()
    print(text)
    atomic_write_text(out / "comparison.md", text + "\n")
    atomic_write_json(out / "comparison.json", {"suite": suite.name, "runs": dict(runs)})
    print(f"\nwrote {out / 'comparison.md'} and comparison.json")
    return 0


def _setup_differences(folder: Path, setup, suite) -> list[str]:
    """Where the run in ``folder`` (its ``config.json``) was made by another setup than
    ``setup`` on ``suite``: the policies' names, arguments, code (SHA-256) and
    ``describe()`` (a checkpoint's hash, its settings), the env overrides and the suite's
    episodes. Paths are compared by file name only (``_without_paths``): the run may come
    from another clone."""
    from fa_marl.common.files import to_jsonable
    from fa_marl.evaluation.run_folder import load_run
    from fa_marl.training.run import json_differences

    now = to_jsonable({**setup.describe(), "suite_fingerprint": suite.fingerprint()})
    stored = load_run(folder)["config"]
    stored = {k: stored.get(k) for k in now}
    return json_differences(_without_paths(stored), _without_paths(now))


def _without_paths(record):
    """``record`` (a JSON tree) with source files' paths (``file``) dropped and checkpoint
    paths (``checkpoint``, ``*_checkpoint``) cut to their file names; a checkpoint's own
    hash, where ``describe()`` gives one, still tells two files apart."""
    if isinstance(record, list):
        return [_without_paths(v) for v in record]
    if not isinstance(record, dict):
        return record
    out = {}
    for key, value in record.items():
        if key == "file":
            continue
        if (key == "checkpoint" or str(key).endswith("_checkpoint")) and isinstance(value, str):
            value = Path(value).name
        out[key] = _without_paths(value)
    return out


def _label_of(setup, suite) -> str:
    from fa_marl.evaluation.summary import conditions_label

    return conditions_label(suite.name, setup.person_label, setup.env_overrides)


# -- suite, show, bench -------------------------------------------------------------------------
def cmd_suite(args) -> int:
    from fa_marl.evaluation.suite import suite_names

    if args.name is None:
        from fa_marl.evaluation.suite import get_suite

        for name in suite_names():
            suite = get_suite(name)
            print(f"{name}: {len(suite)} episodes, version {suite.version}. {suite.description}")
        print("\n`fa-marl suite NAME` prints a suite's episodes.")
        return 0
    print(_resolve_suite(args.name).describe())
    return 0


def cmd_show(args) -> int:
    from fa_marl.evaluation.run_folder import RunFolderError, load_run
    from fa_marl.evaluation.tables import comparison_table, run_label, summary_table

    runs = []
    for folder in args.runs:
        try:
            runs.append(load_run(folder))
        except RunFolderError as err:
            raise CommandError(str(err), 1) from None
    if len(runs) == 1:
        print(summary_table(runs[0]["summary"]))
    else:
        labels = [run_label(run["summary"], run["config"]) for run in runs]
        print(comparison_table([run["summary"] for run in runs], labels))
    return 0


def cmd_bench(args) -> int:
    try:
        benchmark = importlib.import_module("fa_marl.benchmark")
    except ModuleNotFoundError as err:
        if err.name != "fa_marl.benchmark":
            raise
        raise CommandError("fa_marl.benchmark is not available in this installation") from None
    result = benchmark.main(args.bench_args)
    return result if isinstance(result, int) else 0


# -- parser ---------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    from fa_marl.config import ROUTE_TYPES, START_PLACEMENTS
    from fa_marl.evaluation.suite import DENSITIES, DENSITY_OBSTACLES

    parser = argparse.ArgumentParser(
        prog="fa-marl",
        description="fa-marl: a follow-ahead robot navigation benchmark (the robot keeps "
        "1.5 m in front of a walking person). Every method is evaluated on the same fixed "
        "suite of scenarios with the same metrics.",
        epilog="Run `fa-marl COMMAND --help` for a command's options.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    demo = sub.add_parser(
        "demo",
        help="one episode of a policy (default: the heuristic), in a window or to a GIF",
        description="Run one episode of a policy (default: the distance heuristic) with a "
        "person policy (default: scripted). With a display (DISPLAY or WAYLAND_DISPLAY set) it "
        "is shown in a window; otherwise, or with --no-window, it is written to a GIF (or MP4) "
        "file. Then the episode's metrics are printed. This is the one video command.",
    )
    demo.add_argument("--policy", default="heuristic", help="policy name (default: heuristic)")
    demo.add_argument("--seed", type=nonnegative_int, default=0, help="scenario seed (default: 0)")
    demo.add_argument(
        "--route",
        choices=ROUTE_TYPES,
        default="zigzag",
        help="the person's route type (default: zigzag)",
    )
    demo.add_argument(
        "--placement",
        choices=START_PLACEMENTS,
        default="behind",
        help="where the robot starts relative to the person (default: behind)",
    )
    demo.add_argument(
        "--density",
        choices=DENSITIES,
        default="sparse",
        help="obstacle density: "
        + ", ".join(f"{d} = {n}" for d, n in DENSITY_OBSTACLES.items())
        + " obstacles (default: sparse)",
    )
    _add_setup_options(demo)
    demo.add_argument(
        "--out",
        default="fa_marl_demo.gif",
        help="video file written when there is no window, .gif or .mp4 (default: fa_marl_demo.gif)",
    )
    demo.add_argument(
        "--fps",
        type=float,
        default=None,
        help="video frames per second (default: 10 / frame skip, i.e. real time)",
    )
    demo.add_argument(
        "--lidar",
        choices=("none", "hits", "rays"),
        default="none",
        help="how the video draws the lidar (default: none; rays make GIFs about 7x larger; "
        "the window always shows the rays)",
    )
    demo.add_argument(
        "--frame-skip",
        type=positive_int,
        default=2,
        help="write every k-th frame (default: 2; with --fps 5 the video plays in real time)",
    )
    demo.add_argument(
        "--no-window", action="store_true", help="write the video even if a display exists"
    )
    demo.set_defaults(func=cmd_demo)

    def add_run_options(p) -> None:
        p.add_argument(
            "--suite", default="v1", help="suite name (default: v1; see `fa-marl suite`)"
        )
        p.add_argument(
            "--workers",
            type=positive_int,
            default=min(2, os.cpu_count() or 1),
            help="worker processes (default: min(2, CPU count))",
        )
        p.add_argument(
            "--seed",
            type=nonnegative_int,
            default=None,
            help="re-draw the suite's scenarios with seeds SEED + index; the run is labelled "
            "SUITE@seedSEED and is not comparable with SUITE (default: the suite's own seeds)",
        )
        add_backend_options(p)
        p.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")

    ev = sub.add_parser(
        "eval",
        help="evaluate a policy on a suite; print a table and write a run folder",
        description="Evaluate a policy on every episode of an evaluation suite, in parallel "
        "processes (results do not depend on the number of workers). Prints the results "
        "(overall, per route type, density and start placement; mean ± 95% CI) and writes a "
        "run folder: config.json (policies, env config and overrides, suite, code version, "
        "seeds), episodes.csv, summary.json and plots. --policy takes a registered name, an "
        "entry point of the group fa_marl.policies, or MODULE:CLASS for your own policy.",
    )
    ev.add_argument("--policy", required=True, help="policy name, e.g. heuristic, oracle")
    add_run_options(ev)
    _add_setup_options(ev)
    ev.add_argument(
        "--out",
        default=None,
        help="run folder to create; must not exist or be empty "
        "(default: runs/POLICY-SUITE-TIMESTAMP)",
    )
    ev.set_defaults(func=cmd_eval)

    pl = sub.add_parser(
        "plausibility",
        help="is a person policy still a pedestrian? its motion beside the scripted person's",
        description="Run the robot policy (default heuristic) with the given person and with "
        "the scripted person on a suite (episodes do not end when the robot is lost) and "
        "print, for both: route completion rate, mean speed, path length over route length, "
        "50th/95th percentiles of |turn rate|, |speed change| and |turn-rate change| per "
        "step, person-obstacle collision rate, and the robot's front-zone fraction.",
    )
    pl.add_argument("--policy", default="heuristic", help="robot policy (default: heuristic)")
    add_run_options(pl)
    _add_setup_options(pl)
    pl.add_argument("--json", default=None, metavar="FILE", help="also write the reports")
    pl.set_defaults(func=cmd_plausibility)

    cmp = sub.add_parser(
        "compare",
        help="evaluate every available policy on one suite and print one table",
        description="Evaluate every registered policy whose requirements are met (shipped "
        "checkpoints found), or those named by --policies, on one suite; one run folder per "
        "policy under --out (an existing complete one is reused, so an interrupted comparison "
        "resumes), then one table (overall, and front-zone fraction per route type), also "
        "written to OUT/comparison.md and comparison.json.",
    )
    cmp.add_argument(
        "--policies", default=None, help="comma-separated policy names (default: all available)"
    )
    add_run_options(cmp)
    _add_setup_options(cmp, policy=False)
    cmp.add_argument(
        "--out", default=None, help="folder for the run folders (default: runs/compare-SUITE)"
    )
    cmp.set_defaults(func=cmd_compare)

    su = sub.add_parser(
        "suite",
        help="describe an evaluation suite",
        description="Without NAME, list the suites; with NAME, print the suite's definition "
        "(index, route, placement, density, seed of every episode) and its fingerprint.",
    )
    su.add_argument("name", nargs="?", default=None, help="suite name, e.g. v1 or smoke")
    su.set_defaults(func=cmd_suite)

    show = sub.add_parser(
        "show",
        help="print the results table of one or more run folders",
        description="Read run folders written by `fa-marl eval`: one folder prints its full "
        "table, several print one overall row per run (a comparison table, markdown).",
    )
    show.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folder(s)")
    show.set_defaults(func=cmd_show)

    bench = sub.add_parser(
        "bench",
        help="environment and planner throughput",
        description="Measure environment steps/s and planner calls/s (fa_marl.benchmark); "
        "all further arguments are passed to it (try `fa-marl bench --help`).",
        add_help=False,
    )
    bench.add_argument("bench_args", nargs=argparse.REMAINDER, help="arguments for the benchmark")
    bench.set_defaults(func=cmd_bench)

    for module_name in SUBCOMMAND_MODULES:
        module = _import_optional(module_name)
        if module is not None:
            module.register(sub)
    return parser


def _import_optional(name: str):
    """Import ``name``; None if it (or a package above it) does not exist."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as err:
        if err.name is not None and (name == err.name or name.startswith(err.name + ".")):
            return None
        raise


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    cli_args.CURRENT_ARGV = argv
    parser = build_parser()
    if argv and argv[0] == "bench":
        # Everything after `bench` belongs to the benchmark, options included (argparse's
        # REMAINDER would reject a leading option).
        args = argparse.Namespace(command="bench", bench_args=argv[1:], func=cmd_bench)
    else:
        args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        status = args.func(args)
    except CommandError as err:
        print(f"fa-marl {args.command}: error: {err}", file=sys.stderr)
        return err.status
    except KeyboardInterrupt:
        print("fa-marl: interrupted", file=sys.stderr)
        return 130
    return 0 if status is None else int(status)


if __name__ == "__main__":
    sys.exit(main())
