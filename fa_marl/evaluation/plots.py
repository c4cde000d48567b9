"""The plots an evaluation run writes (PNG, matplotlib's headless Agg backend).

* ``by_route.png``: front-zone fraction and return per route type, mean with 95% CI.
* ``episode_returns.png``: every episode's own return (never a running sum across episodes,
  the seed study's mistake), coloured by route type, with the overall mean and its CI.
* ``trajectories.png``: one panel per route type (its first dense episode): the person's
  path, the robot's path, obstacles, start and end markers, in the renderer's colours
  (``fa_marl.envs.colours``: robot blue, person orange, obstacles grey, moving ones purple).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from fa_marl.config import ROUTE_TYPES, EnvConfig
from fa_marl.envs import colours

#: The renderer's colours as matplotlib 0-1 RGB, so plots and frames read the same way.
ROBOT_RGB = colours.mpl(colours.ROBOT_COLOR)
PERSON_RGB = colours.mpl(colours.PERSON_COLOR)
ROUTE_RGB = colours.mpl(colours.ROUTE_WALKED)
ROUTE_END_RGB = colours.mpl(colours.ROUTE_END)
OBSTACLE_RGB = colours.mpl(colours.OBSTACLE)
MOVING_RGB = colours.mpl(colours.MOVING)

PLOT_FILES = ("by_route.png", "episode_returns.png", "trajectories.png")
_COLOURS = dict(zip(ROUTE_TYPES, ("C0", "C1", "C2", "C3", "C4")))


def _figure(**kwargs):
    """A pyplot-free figure (no global state, no GUI backend; savefig renders with Agg)."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def _ci(value: float | None) -> float:
    return 0.0 if value is None or not math.isfinite(value) else float(value)


def plot_by_route(summary: dict[str, Any], path: str | os.PathLike) -> None:
    """Bar charts of front-zone fraction and return per route type, with 95% CIs."""
    routes = list(summary["by_route"])
    stats = [summary["by_route"][r] for r in routes]
    fig = _figure(figsize=(10, 3.8))
    axes = fig.subplots(1, 2)
    for ax, key, label in (
        (axes[0], "front_zone_frac", "front-zone fraction of steps"),
        (axes[1], "return_mean", "episode return"),
    ):
        means = [s[key] for s in stats]
        errors = [_ci(s.get(f"{key}_ci95")) for s in stats]
        ax.bar(
            routes,
            means,
            yerr=errors,
            capsize=4,
            color=[_COLOURS.get(r, "C7") for r in routes],
        )
        ax.set_ylabel(label)
        ax.tick_params(axis="x", rotation=20)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 1)
    fig.suptitle(
        f"{summary['policy']} on {summary['suite']}: mean per route type, 95% CI "
        f"({summary['episodes']} episodes)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    fig.savefig(path, dpi=110)


def plot_episode_returns(summary: dict[str, Any], results: list, path: str | os.PathLike) -> None:
    """Each episode's return (the sum of that episode's rewards only) against its index."""
    fig = _figure(figsize=(10, 3.8))
    ax = fig.subplots()
    for route in ROUTE_TYPES:
        picked = [r for r in results if r.spec.route_type == route]
        if picked:
            ax.scatter(
                [r.index for r in picked],
                [r.metrics["return"] for r in picked],
                s=14,
                color=_COLOURS[route],
                label=route,
            )
    overall = summary["overall"]
    mean, ci = overall["return_mean"], _ci(overall["return_mean_ci95"])
    ax.axhline(mean, color="k", lw=1, label=f"mean {mean:.1f} ± {ci:.1f}")
    if ci:
        ax.axhspan(mean - ci, mean + ci, color="k", alpha=0.1)
    ax.set_xlabel("episode index in the suite")
    ax.set_ylabel("episode return (per episode, not cumulative)")
    ax.set_title(f"{summary['policy']} on {summary['suite']}: per-episode returns")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _gallery_picks(results: list) -> list:
    """Per route type: the first dense episode, else the one with the most obstacles."""
    picks = []
    for route in ROUTE_TYPES:
        candidates = [r for r in results if r.spec.route_type == route]
        if candidates:
            picks.append(max(candidates, key=lambda r: (r.spec.n_obstacles, -r.index)))
    return picks


def plot_trajectory_gallery(results: list, config: EnvConfig, path: str | os.PathLike) -> None:
    """One panel per route type: person path, robot path and the obstacles (world frame)."""
    trajectory_figure(results, config).savefig(path, dpi=110)


def trajectory_figure(results: list, config: EnvConfig):
    """The figure of ``plot_trajectory_gallery`` (a matplotlib ``Figure``, not saved)."""
    from matplotlib.patches import Circle, Polygon, Rectangle

    from fa_marl.envs.geometry import box_corners
    from fa_marl.evaluation.suite import suite_scenario

    picks = _gallery_picks(results)
    n = max(len(picks), 1)
    fig = _figure(figsize=(3.6 * n, 3.9))
    axes = fig.subplots(1, n, squeeze=False)
    for ax, result in zip(axes[0], picks):
        _, scenario = suite_scenario(result.spec, config)
        size = scenario.arena_size
        ax.add_patch(Rectangle((0, 0), size, size, fill=False, color="k", lw=1))
        for x, y, r in scenario.circles:
            ax.add_patch(Circle((x, y), r, color=OBSTACLE_RGB))
        for box in scenario.boxes:
            ax.add_patch(Polygon(box_corners(*box), closed=True, color=OBSTACLE_RGB))
        for x, y, r, *_ in scenario.moving:
            ax.add_patch(Circle((x, y), r, color=MOVING_RGB, alpha=0.6))
        ax.plot(*scenario.route.T, color=ROUTE_RGB, lw=0.8, ls=":", label="route")
        ax.plot(*scenario.route[-1], "o", mfc="none", color=ROUTE_END_RGB, ms=6)
        person, robot = result.person_poses, result.robot_poses
        ax.plot(person[:, 0], person[:, 1], color=PERSON_RGB, lw=1.5, label="person")
        ax.plot(robot[:, 0], robot[:, 1], color=ROBOT_RGB, lw=1.5, label="robot")
        ax.plot(*person[0, :2], "o", color=PERSON_RGB, ms=5)
        ax.plot(*robot[0, :2], "o", color=ROBOT_RGB, ms=5)
        ax.plot(*person[-1, :2], "s", color=PERSON_RGB, ms=5)
        marker = "x" if result.end_reason in ("obstacle_collision", "person_collision") else "s"
        ax.plot(*robot[-1, :2], marker, color=ROBOT_RGB, ms=7 if marker == "x" else 5)
        for pose, radius, colour in (
            (robot[-1], config.robot.radius, ROBOT_RGB),
            (person[-1], config.person.radius, PERSON_RGB),
        ):
            ax.add_patch(Circle(pose[:2], radius, fill=False, color=colour, lw=0.8))
        lo = np.minimum(person[:, :2].min(0), robot[:, :2].min(0)) - 1.5
        hi = np.maximum(person[:, :2].max(0), robot[:, :2].max(0)) + 1.5
        centre, half = (lo + hi) / 2, max(hi - lo) / 2
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_aspect("equal")
        ax.set_title(
            f"{result.spec.route_type}, {result.spec.start_placement}, {result.spec.density}\n"
            f"#{result.index}: return {result.metrics['return']:.1f}, {result.end_reason}",
            fontsize=8,
        )
        ax.tick_params(labelsize=7)
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(
        "trajectories, world frame, m (o start, square end, x collision, circles: bodies at "
        "the end; obstacles grey, moving ones purple; ring: route end)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return fig


def write_plots(
    folder: str | os.PathLike, summary: dict[str, Any], results: list, config: EnvConfig
) -> list[Path]:
    """Write all of ``PLOT_FILES`` into ``folder``; returns their paths."""
    folder = Path(folder)
    paths = [folder / name for name in PLOT_FILES]
    plot_by_route(summary, paths[0])
    plot_episode_returns(summary, results, paths[1])
    plot_trajectory_gallery(results, config, paths[2])
    return paths
