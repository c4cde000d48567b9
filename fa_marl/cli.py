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

SUBCOMMAND_MODULES = ("fa_marl.hinn.cli",)
"""Modules that add subcommands through ``register(subparsers)``."""


class CommandError(Exception):
    """A failure to report as ``fa-marl: error: ...`` with an exit status."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status


# -- demo -----------------------------------------------------------------------------------
def has_display() -> bool:
    """True when a window can be shown: an X11 or Wayland display and no dummy SDL driver."""
    if os.environ.get("SDL_VIDEODRIVER", "").lower() in ("dummy", "offscreen"):
        return False
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_demo(args) -> int:
    from fa_marl.algos.policies import make_policy
    from fa_marl.envs import FollowAheadEnv, ScriptedHuman
    from fa_marl.evaluation.runner import episode_table, policy_config, run_episode
    from fa_marl.evaluation.suite import EpisodeSpec, suite_scenario

    _resolve_policy(args.policy)
    spec = EpisodeSpec(0, args.route, args.placement, args.density, args.seed)
    config, scenario = suite_scenario(spec, policy_config(args.policy))
    policy = make_policy(args.policy, config)
    human = ScriptedHuman(config)
    window = has_display() and not args.no_window
    print(
        f"demo: {args.policy} on a {spec.route_type} route, robot starting {spec.start_placement},"
        f" {spec.density} obstacles ({scenario.n_obstacles}), seed {spec.seed}"
    )
    if window:
        env = FollowAheadEnv(config, render_mode="human")
        try:
            result = run_episode(env, policy, scenario, spec, human)
        finally:
            env.close()
    else:
        from fa_marl.envs.video import VideoWriter

        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        env = FollowAheadEnv(config, render_mode="rgb_array")
        try:
            with VideoWriter(out, fps=args.fps) as video:
                result = run_episode(
                    env, policy, scenario, spec, human, on_step=lambda e: video.append(e.render())
                )
        except (ValueError, RuntimeError) as err:
            raise CommandError(f"demo to {out} failed: {err}") from None
        finally:
            env.close()
        print(f"no window (no display, or --no-window): wrote {out}")
    metrics, reason = result.metrics, result.end_reason
    print()
    print(episode_table(metrics, reason))
    return 0


# -- eval -----------------------------------------------------------------------------------
def _resolve_policy(name: str) -> None:
    from fa_marl.algos.policies import policy_class

    try:
        policy_class(name)
    except KeyError as err:
        raise CommandError(err.args[0], 2) from None


def _resolve_suite(name: str):
    from fa_marl.evaluation.suite import get_suite

    try:
        return get_suite(name)
    except KeyError as err:
        raise CommandError(err.args[0], 2) from None


def _parse_kwargs(pairs: list[str]) -> dict:
    """``KEY=VALUE`` strings to a dict; values parsed as JSON when possible, else strings."""
    import json

    out = {}
    for pair in pairs:
        if "=" not in pair:
            raise CommandError(f"--policy-arg expects KEY=VALUE, got {pair!r}", 2)
        key, value = pair.split("=", 1)
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def cmd_eval(args) -> int:
    from fa_marl.algos.policies import make_policy
    from fa_marl.evaluation.runner import (
        evaluate,
        policy_config,
        summary_table,
        timestamp,
        write_run,
    )

    _resolve_policy(args.policy)
    suite = _resolve_suite(args.suite)
    if args.seed is not None:
        suite = suite.reseeded(args.seed)
    if args.workers < 1:
        raise CommandError(f"--workers must be >= 1, got {args.workers}", 2)
    policy_kwargs = _parse_kwargs(args.policy_arg)
    out = Path(args.out or Path("runs") / f"{args.policy}-{suite.name}-{timestamp()}")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise CommandError(f"run folder {out} already exists and is not empty", 1)
    config = policy_config(args.policy)
    try:
        make_policy(args.policy, config, **policy_kwargs)
    except (TypeError, ValueError) as err:
        raise CommandError(f"policy {args.policy!r} rejected its arguments: {err}", 2) from None
    except (RuntimeError, OSError) as err:  # e.g. a missing or corrupt checkpoint
        raise CommandError(f"policy {args.policy!r} could not be built: {err}", 1) from None
    start = time.perf_counter()
    try:
        results = evaluate(
            args.policy,
            suite,
            workers=args.workers,
            config=config,
            policy_kwargs=policy_kwargs,
            progress=not args.no_progress,
        )
    except RuntimeError as err:  # e.g. the source changed under a running evaluation
        raise CommandError(str(err), 1) from None
    wall = time.perf_counter() - start
    try:
        summary = write_run(
            out,
            results,
            args.policy,
            suite,
            config,
            policy_kwargs=policy_kwargs,
            extra_config={"workers": args.workers, "wall_time_s": round(wall, 2)},
            plots=not args.no_plots,
        )
    except FileExistsError as err:
        raise CommandError(str(err), 1) from None
    print(summary_table(summary))
    steps = sum(r.trace.length for r in results)
    print(
        f"\n{len(results)} episodes, {steps} steps in {wall:.1f} s with {args.workers} "
        f"worker(s); run folder: {out}"
    )
    return 0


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
    from fa_marl.evaluation.runner import (
        RunFolderError,
        comparison_table,
        load_run,
        run_label,
        summary_table,
    )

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
        help="one episode of the heuristic, in a window or written to a GIF",
        description="Run one episode of a policy (default: the distance heuristic) with a "
        "scripted person. With a display (DISPLAY or WAYLAND_DISPLAY set) it is shown in a "
        "window; otherwise, or with --no-window, it is written to a GIF (or MP4) file. "
        "Then the episode's metrics are printed.",
    )
    demo.add_argument("--policy", default="heuristic", help="policy name (default: heuristic)")
    demo.add_argument("--seed", type=int, default=0, help="scenario seed (default: 0)")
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
    demo.add_argument(
        "--out",
        default="fa_marl_demo.gif",
        help="video file written when there is no window, .gif or .mp4 (default: fa_marl_demo.gif)",
    )
    demo.add_argument("--fps", type=float, default=10.0, help="video frames per second")
    demo.add_argument(
        "--no-window", action="store_true", help="write the video even if a display exists"
    )
    demo.set_defaults(func=cmd_demo)

    ev = sub.add_parser(
        "eval",
        help="evaluate a policy on a suite; print a table and write a run folder",
        description="Evaluate a registered policy on every episode of an evaluation suite, "
        "in parallel processes (results do not depend on the number of workers). Prints the "
        "results (overall, per route type, per density; mean ± 95% CI) and writes a run "
        "folder: config.json (env config, policy, suite, code version, seeds), episodes.csv, "
        "summary.json and plots (by_route.png, episode_returns.png, trajectories.png).",
    )
    ev.add_argument("--policy", required=True, help="policy name, e.g. heuristic, oracle")
    ev.add_argument("--suite", default="v1", help="suite name (default: v1; see `fa-marl suite`)")
    ev.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="worker processes (default: min(2, CPU count))",
    )
    ev.add_argument(
        "--out",
        default=None,
        help="run folder to create; must not exist or be empty "
        "(default: runs/POLICY-SUITE-TIMESTAMP)",
    )
    ev.add_argument(
        "--seed",
        type=int,
        default=None,
        help="re-draw the suite's scenarios with seeds SEED + index; the run is labelled "
        "SUITE@seedSEED and is not comparable with SUITE (default: the suite's own seeds)",
    )
    ev.add_argument(
        "--policy-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="keyword argument for the policy (repeatable; VALUE parsed as JSON), "
        "e.g. --policy-arg lookahead=1.5 for the oracle",
    )
    ev.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.set_defaults(func=cmd_eval)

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
