"""Argument types and helpers shared by the ``fa-marl`` subcommands (``fa_marl.cli`` and the
subcommand modules it loads, e.g. ``fa_marl.hinn.cli``, ``fa_marl.algos.td3.cli``)."""

from __future__ import annotations

import argparse
import shlex
import sys

#: the arguments ``fa_marl.cli.main(argv)`` was called with (None: read ``sys.argv``), so a
#: command started from Python records its own arguments, not the interpreter's
CURRENT_ARGV: list[str] | None = None


def command_line(prefix: tuple[str, ...] = ()) -> str:
    """The command that is running, as ``fa-marl ...`` (recorded in manifests). ``prefix``
    (e.g. ``("train", "td3")``) is put in front when the module was run on its own
    (``python -m ...``) and the arguments lack it."""
    args = sys.argv[1:] if CURRENT_ARGV is None else list(CURRENT_ARGV)
    if prefix and tuple(args[: len(prefix)]) != prefix:
        args = [*prefix, *args]
    return "fa-marl " + " ".join(shlex.quote(a) for a in args)


def layer_sizes(text: str) -> tuple[int, ...]:
    """``"256,256"`` -> ``(256, 256)``: hidden layer sizes, each >= 1."""
    try:
        sizes = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated ints, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"expected positive layer sizes, got {text!r}")
    return sizes


def nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    value = nonnegative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def add_backend_options(parser: argparse.ArgumentParser) -> None:
    """``--backend local|ray`` and ``--ray-address`` (``fa_marl.common.ray_backend``)."""
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="where the jobs run: local processes (default) or Ray tasks (an embedded local "
        "Ray with --workers CPUs, or the cluster at --ray-address / RAY_ADDRESS); the "
        "results are the same",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="Ray cluster to connect to (default: RAY_ADDRESS, else an embedded local Ray)",
    )


def goal_box(text: str) -> tuple[float, float, float, float]:
    """``--goal-box``: four comma-separated distances in m."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise argparse.ArgumentTypeError(
            f"expected AHEAD_MIN,AHEAD_MAX,LEFT_MIN,LEFT_MAX in m, got {text!r}"
        )
    return values
