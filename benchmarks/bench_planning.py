"""Cost of the global planner by PELC sequences (baselines.mca_analytic.planner), one core.

    python -m benchmarks.bench_planning [--layouts N] [--suite validation|train] [--clock wall|cpu] [--env ID ...]

For each MCAWaypoint layout family (MCAWaypoint-v0 = cluttered, MCAWaypointDynamic-v0 = dynamic,
MCAWaypointCorridor-v0 = corridor, MCAWaypointDense-v0 = dense; ``--env`` picks some) and each
of the first N layouts of the suite, with the default ``PlannerConfig``:

- per episode: one plan from the start through every waypoint, with every obstacle at its
  initial place (moving ones taken as static, as the planner does), the walls as given;
- per replanning: a plan from each pose of that plan where Algorithm 1 switches to the next
  waypoint (with the planned speed and steering there) through the remaining waypoints, as a
  replanning policy would ask at a waypoint.

It prints the median, the 99th percentile and the largest planning time, the share of layouts
with a plan (None is the planner's "no valid sequence"), and the median number of simulated
candidates. The ``test`` suite is refused: nothing is measured or tuned on it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines.mca_analytic.planner import PlannedPath, PlannerConfig, plan_path
from mca_gym.scenarios.generator import generate_scenario, suite_seeds
from mca_gym.scenarios.schema import Scenario
from mca_gym.simulator.vehicle import VehicleParams

FAMILIES = {
    "MCAWaypoint-v0": "cluttered",
    "MCAWaypointDynamic-v0": "dynamic",
    "MCAWaypointCorridor-v0": "corridor",
    "MCAWaypointDense-v0": "dense",
}
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def planner_inputs(scenario: Scenario) -> tuple[list, list, list]:
    """(waypoints, obstacle rows (h, k, a, b, Omega), walls) of a layout, in its world frame."""
    obstacles = [(o.center[0], o.center[1], o.axes[0], o.axes[1], o.angle) for o in scenario.obstacles]
    return [list(w) for w in scenario.waypoints], obstacles, [list(map(list, w)) for w in scenario.walls]


def timed_plan(clock, *args) -> tuple[PlannedPath | None, float]:
    start = clock()
    path = plan_path(*args)
    return path, clock() - start


def replanning_starts(path: PlannedPath) -> list[tuple[int, tuple[float, ...]]]:
    """(next waypoint, pose with speed and steering) at each waypoint switch of a plan."""
    params = VehicleParams()
    out = []
    for i in np.flatnonzero(np.diff(path.waypoint_index)).tolist():
        gamma = float(np.arctan(path.curvature[i] * params.wheelbase))
        out.append((int(path.waypoint_index[i + 1]), (path.x[i], path.y[i], path.theta[i], path.speed[i], gamma)))
    return out


def summary(times: list[float]) -> str:
    if not times:
        return "no plans"
    t = np.asarray(times)
    return f"median {np.median(t):.3f} s, p99 {np.percentile(t, 99):.3f} s, max {t.max():.3f} s"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--layouts", type=int, default=200, help="first N layouts of the suite")
    parser.add_argument("--suite", default="validation", choices=("validation", "train"))
    parser.add_argument("--clock", default="cpu", choices=tuple(CLOCKS), help="process CPU time (default) or wall time")
    parser.add_argument("--env", nargs="+", default=list(FAMILIES), choices=list(FAMILIES), help="layout families")
    args = parser.parse_args(argv)
    clock = CLOCKS[args.clock]
    params, config = VehicleParams(), PlannerConfig()
    seeds = suite_seeds(args.suite)[: args.layouts]
    shown = ", ".join(f"{k}={v}" for k, v in vars(config).items() if k != "mca")
    print(f"planner on the first {len(seeds)} {args.suite} layouts, one core, {args.clock} time; PlannerConfig({shown})")
    for env_id in args.env:
        difficulty = FAMILIES[env_id]
        episode, replan, found, candidates = [], [], 0, []
        for seed in seeds:
            scenario = generate_scenario(seed, difficulty)
            waypoints, obstacles, walls = planner_inputs(scenario)
            path, dt = timed_plan(clock, scenario.start, waypoints, obstacles, walls, params, config)
            episode.append(dt)
            if path is None:
                continue
            found += 1
            candidates.append(len(path.candidates))
            for index, pose in replanning_starts(path):
                _, dt = timed_plan(clock, pose, waypoints[index:], obstacles, walls, params, config)
                replan.append(dt)
        print(
            f"{env_id}: plan found on {found}/{len(seeds)} layouts; candidates simulated: median "
            f"{np.median(candidates or [0]):.0f}, most {max(candidates or [0])} (max_candidates {config.max_candidates})"
        )
        print(f"  per episode:    {summary(episode)}")
        print(f"  per replanning: {summary(replan)} ({len(replan)} replans from the waypoint switches)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
