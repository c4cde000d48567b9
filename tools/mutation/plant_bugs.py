"""Plant the bugs of issue 13 (and a few more), one at a time, in a copy of the committed
tree, and check that the contract tests catch each one.

    .venv/bin/python tools/mutation/plant_bugs.py [BUG ...]

Prints CAUGHT (a contract test failed) or MISSED per bug, with the first failing test.
"""

import sys

from planting import committed_copy, plant_each

BUGS = {
    "bearing_radians": (
        "fa_marl/envs/follow_ahead.py",
        'info["bearing_deg"],\n                person_hit',
        'math.radians(info["bearing_deg"]),\n                person_hit',
    ),
    "snapshot_skips_history": ("fa_marl/envs/follow_ahead.py", '        "history",\n', ""),
    "clearance_ignores_boxes": (
        "fa_marl/envs/kernels.py",
        "    for k in range(boxes.shape[0]):\n        dx, dy = x - boxes[k, 0], y - boxes[k, 1]",
        "    for k in range(0):\n        dx, dy = x - boxes[k, 0], y - boxes[k, 1]",
    ),
    "oracle_wrong_frame": (
        "fa_marl/algos/oracle.py",
        "to_frame(goal_world, person_now)",
        "to_frame(goal_world, future)",
    ),
    "human_skips_validation": (
        "fa_marl/envs/follow_ahead.py",
        "_check_action(\n            HUMAN_AGENT, actions[HUMAN_AGENT]\n        )",
        "np.clip(np.asarray(actions[HUMAN_AGENT], float), -1, 1)",
    ),
    "lost_never_ends": (
        "fa_marl/envs/follow_ahead.py",
        '            or (cfg.terminate_on_lost and bool(info["lost"]))\n',
        "",
    ),
    "v1_config_changed": (
        "fa_marl/config.py",
        "lost_distance: float = 5.0",
        "lost_distance: float = 6.0",
    ),
    "v1_time_limit": ("fa_marl/config.py", "max_steps: int = 400", "max_steps: int = 500"),
    "prev_action_not_snapshotted": ("fa_marl/envs/follow_ahead.py", '        "prev_action",\n', ""),
    "progress_not_snapshotted": (
        "fa_marl/envs/follow_ahead.py",
        '        "_progress_index",\n',
        "",
    ),
    "clearance_ignores_walls": (
        "fa_marl/envs/kernels.py",
        "best = min(x, y, size - x, size - y)",
        "best = np.inf",
    ),
    "history_ignores_stride": (
        "fa_marl/envs/follow_ahead.py",
        "if self.steps % cfg.history_stride == 0:",
        "if True:",
    ),
    "human_reward_zero": (
        "fa_marl/envs/follow_ahead.py",
        "(self._progress_index - progress_before) * ROUTE_STEP",
        "0.0",
    ),
    "obstacle_term_ignored": (
        "fa_marl/envs/follow_ahead.py",
        "obstacle_hit,\n                cfg.best_distance",
        "False,\n                cfg.best_distance",
    ),
    "state_box_radius": (
        "fa_marl/envs/follow_ahead.py",
        "0.5 * math.hypot(w, h), 1)",
        "max(w, h), 1)",
    ),
    "placement_left_right_swapped": (
        "fa_marl/envs/scenario.py",
        '"beside_left": (0.0, d), "beside_right": (0.0, -d)',
        '"beside_left": (0.0, -d), "beside_right": (0.0, d)',
    ),
    "truncate_switch_ignored": (
        "fa_marl/envs/follow_ahead.py",
        "route_done = cfg.truncate_on_route_end and",
        "route_done = ",
    ),
}


def main() -> None:
    tree = committed_copy("fa-marl-plant-")
    tests = sorted(str(p.relative_to(tree)) for p in (tree / "tests").glob("test_contract_*.py"))
    tests += sorted(str(p.relative_to(tree)) for p in (tree / "tests").glob("test_property_*.py"))
    plant_each(tree, BUGS, tests, sys.argv[1:])


if __name__ == "__main__":
    main()
