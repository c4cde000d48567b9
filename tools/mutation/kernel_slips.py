"""Plant slips in the single env's compiled kernels, one at a time, in a copy of the
committed tree, and check that their tests catch each one.

    .venv/bin/python tools/mutation/kernel_slips.py [SLIP ...]

mutmut does not mutate decorated functions, so the numba kernels (``@njit``) get no mutants
of their own; these slips stand in for them: each is a plausible bug in
``fa_marl/envs/step_kernels.py`` or in the lidar and clearance kernels of
``fa_marl/envs/kernels.py`` (the single env's and the batched env's).
Prints CAUGHT (a test failed) or MISSED per slip, with the first failing test. Each run
recompiles the slipped module's kernels (a few seconds to a minute).
"""

import sys

from planting import committed_copy, plant_each

STEP = "fa_marl/envs/step_kernels.py"
KERNELS = "fa_marl/envs/kernels.py"
FRAME = "return fma(dy, s, dx * c) + 0.0, fma(dy, c, dx * -s) + 0.0"
SLIPS = {
    "frame_signed_zero": (STEP, FRAME, "return fma(dy, s, dx * c), fma(dy, c, dx * -s)"),
    "frame_unfused": (STEP, FRAME, "return dx * c + dy * s + 0.0, fma(dy, c, dx * -s) + 0.0"),
    "frame_mirrored": (STEP, FRAME, "return fma(dy, s, dx * c) + 0.0, fma(dy, c, dx * s) + 0.0"),
    "clip_top_missing": (
        STEP,
        "    if v > 1.0:\n        return np.float32(1.0)",
        "    if v > 1.0:\n        return v",
    ),
    "velocity_scale_transposed": (
        STEP,
        "_unit(velocity[a, m] / velocity_scale[a, m])",
        "_unit(velocity[a, m] / velocity_scale[m, a])",
    ),
    "prev_action_swapped": (
        STEP,
        "robot[4 * k + 5] = prev_action[0]\n    robot[4 * k + 6] = prev_action[1]",
        "robot[4 * k + 5] = prev_action[1]\n    robot[4 * k + 6] = prev_action[0]",
    ),
    "robot_reads_person_lidar": (
        STEP,
        "robot[4 * k + 7 + r] = lidar[0, r] / lidar_range",
        "robot[4 * k + 7 + r] = lidar[1, r] / lidar_range",
    ),
    "human_lidar_scaled": (
        STEP,
        "human[r] = lidar[1, r] / lidar_range",
        "human[r] = _unit(lidar[1, r] / lidar_range * 1.0000001)",
    ),
    "robot_position_from_history": (
        STEP,
        "x, y = in_frame(poses[0, 0], poses[0, 1], px, py, c, s)",
        "x, y = in_frame(history[0, k - 1, 0], history[0, k - 1, 1], px, py, c, s)",
    ),
    "frame_from_history": (
        STEP,
        "px, py, heading = poses[1, 0], poses[1, 1], poses[1, 2]",
        "px, py, heading = history[1, k - 1, 0], history[1, k - 1, 1], history[1, k - 1, 2]",
    ),
    "relative_heading_sign": (
        STEP,
        "_unit(math.sin(rel_heading))",
        "_unit(math.sin(-rel_heading))",
    ),
    "human_reads_robot_velocity": (
        STEP,
        "_unit(velocity[1, m] / velocity_scale[1, m])",
        "_unit(velocity[0, m] / velocity_scale[0, m])",
    ),
    "guidance_stops_short": (
        STEP,
        "i = min(index + offsets[g], last)",
        "i = min(index + offsets[g], last - 1)",
    ),
    "progress_window_short": (
        STEP,
        "range(start, min(start + window, route.shape[0]))",
        "range(start, min(start + window - 1, route.shape[0]))",
    ),
    "progress_last_of_equals": (STEP, "        if d < best:\n", "        if d <= best:\n"),
    "history_time_off": (STEP, "    times[k - 1] = t\n", "    times[k - 1] = t + 0.1\n"),
    "history_not_shifted": (
        STEP,
        "history[a, j, m] = history[a, j + 1, m]",
        "history[a, j, m] = history[a, j, m]",
    ),
    "points_count_without_margin": (
        KERNELS,
        "        n += ranges[r] < max_range - 1e-9 and ranges[r] < reach",
        "        n += ranges[r] < max_range and ranges[r] < reach",
    ),
    "points_reach_inclusive": (
        KERNELS,
        "        n += ranges[r] < max_range - 1e-9 and ranges[r] < reach",
        "        n += ranges[r] < max_range - 1e-9 and ranges[r] <= reach",
    ),
    "points_margin_wide": (
        KERNELS,
        "        if ranges[r] < max_range - 1e-9 and ranges[r] < reach:",
        "        if ranges[r] < max_range - 1e-6 and ranges[r] < reach:",
    ),
    "ray_direction_scaled": (
        KERNELS,
        "                direction = heading[i, a] + angles[r]",
        "                direction = angles[r] + heading[i, a] * 1.0000000001",
    ),
    "moving_circles_dropped": (
        KERNELS,
        "    every[n_static:] = moving\n",
        "    every[n_static:] = moving\n    every = every[:n_static]\n",
    ),
    # the batched env's: its scenes' circles, clearance and per-env bookkeeping
    "group_skips_last_moving": (
        KERNELS,
        "        for j in range(k):\n            if not math.isnan(moving[i, j, 2]):\n"
        "                circles[row] = moving[i, j]",
        "        for j in range(k - 1):\n            if not math.isnan(moving[i, j, 2]):\n"
        "                circles[row] = moving[i, j]",
    ),
    "group_last_static_dropped": (
        KERNELS,
        "for s in range(static_start[i], static_start[i + 1]):",
        "for s in range(static_start[i], static_start[i + 1] - 1):",
    ),
    "clearance_moving_ignored": (
        KERNELS,
        "        out[i] = min(static, scene_clearance(",
        "        out[i] = static + 0 * min(static, scene_clearance(",
    ),
    "clearance_arena_as_a_box": (
        KERNELS,
        "boxes[box_start[i] + n_walls : box_start[i + 1]]",
        "boxes[box_start[i] : box_start[i + 1]]",
    ),
    "observe_envs_first_lidar": (STEP, "            lidar[i],\n", "            lidar[0],\n"),
    "observe_envs_first_guidance": (
        STEP,
        "            guidance[i],\n",
        "            guidance[0],\n",
    ),
    "guidance_envs_padded_route": (
        STEP,
        "guidance_points(routes[i, : route_last[i] + 1], index[i], offsets)",
        "guidance_points(routes[i], index[i], offsets)",
    ),
    "route_indices_window_short": (
        STEP,
        "routes[i, : route_last[i] + 1], start[i], window, points[i, 0], points[i, 1]",
        "routes[i, : route_last[i] + 1], start[i], window - 1, points[i, 0], points[i, 1]",
    ),
}
TESTS = [
    "tests/test_step_kernels.py",
    "tests/test_kernels.py",
    "tests/test_lidar.py",
    "tests/test_batched_kernels.py",
    "tests/test_batched_env.py",
]


def main() -> None:
    plant_each(committed_copy("fa-marl-slips-"), SLIPS, TESTS, sys.argv[1:])


if __name__ == "__main__":
    main()
