"""Benchmark of the manipulation planner (paper §3, Problem 3); prints figures, asserts nothing.

Task: the paper's §5 lift, 100 mm up from the §5 initial grasp (contacts 170°, −50°, 20°) with
the contacts moved to the equilateral optimum, sampled at T0 = 2 ms (eq. (11)).

- direct: scene.xml, nothing in the way: the screw motion of eq. (12) is feasible;
- obstacle: scene_obstacle.xml, whose block stops the straight lift: RRT-Connect around it.
- with --shapes, also the other object shapes (issue 15), each from its grasp of
  models.SHAPE_GRASPS at the §5 start, as tests/planner/test_planning_shapes.py plans them:
  the egg 60 mm up and turned 30° about z, the capsule on end 40 mm up (its contacts rolling
  up the squeeze balance), the rounded box 30 mm up; one plan each (deterministic), its wall
  and CPU time, samples, waypoints and the quality from start to goal.

For each case and seed (the RRT's seed; the direct case is deterministic anyway) the wall time
of ManipulationPlanner.plan() is measured, split into the search (goal contacts, direct check,
RRT, shortcuts) and the sampling at T0 (PlannedPath.sampling_time); the median, min and max
over the seeds are printed, with the path's duration, samples, waypoints and RRT iterations.
A plan is the same for a seed whatever the machine's load (its budget is in iterations), so the
spread between runs is the machine's alone; the wall-time safety cap is set out of reach
(BENCH_TIME_CAP) so that a loaded machine is measured, not aborted.

Run: source scripts/env.sh && PYTHONPATH=tests:$PYTHONPATH python benchmarks/bench_planner.py
     [--seeds N] [--sample-period T0] [--shapes]
(scripts/setup must have built the workspace: cosam_planner comes from ros_ws/install).
"""

import argparse
import statistics
import time

import numpy as np
import pinocchio as pin

from cosam_core.inverse_kinematics import grasp_configuration
from cosam_planner.feasibility import CollisionScene, FeasibilityChecker, FeasibilityConfig
from cosam_planner.planning import ManipulationPlanner, PlannerConfig, measured_state
import models

RADIUS = models.MODEL.object.radius  # [m]
# The planner's wall-time safety cap here [s]: far above any plan of these cases.
BENCH_TIME_CAP = 600.0


def run_case(scene: str, seeds: int, sample_period: float) -> list[dict]:
    hand = models.hand()
    start_pose = models.ball_pose(models.SECTION5_BALL_START)
    goal = models.ball_pose(models.SECTION5_BALL_START + [0.0, 0.0, models.SECTION5_LIFT])
    rows = []
    for seed in range(seeds):
        checker = FeasibilityChecker(hand, CollisionScene(scene, RADIUS))
        planner = ManipulationPlanner(
            checker, PlannerConfig(seed=seed, time_budget=BENCH_TIME_CAP)
        )
        q = grasp_configuration(hand, start_pose, RADIUS, models.SECTION5_INITIAL_ETA)
        start = measured_state(checker, start_pose, q)
        t0 = time.perf_counter()
        result = planner.plan(start, goal, sample_period)
        total = time.perf_counter() - t0
        if not result.success:
            rows.append({'seed': seed, 'ok': False, 'reason': result.reason, 'total': total})
            continue
        path = result.path
        rows.append(
            {
                'seed': seed,
                'ok': True,
                'total': total,
                'sampling': path.sampling_time,
                'method': path.method,
                'duration': path.duration,
                'samples': len(path.states),
                'waypoints': len(path.waypoints),
                'iterations': result.iterations,
                'quality': path.quality[-1],
            }
        )
    return rows


# The goals of the other shapes (tests/planner/test_planning_shapes.py): a lift [m] and a turn
# about z [rad] from the §5 start.
SHAPE_MOTIONS = {
    'egg': (0.06, np.radians(30.0)),
    'capsule': (0.04, 0.0),
    'rounded_box': (0.03, 0.0),
}


def run_shape(shape: str, sample_period: float) -> None:
    """Plan the shape's goal once and print its figures."""
    values, eta, patches = models.SHAPE_GRASPS[shape]
    model = models.MODEL.with_overrides({'object': values})
    hand = models.hand()
    checker = FeasibilityChecker(
        hand, CollisionScene('scene', object_model=model.object), FeasibilityConfig(model)
    )
    planner = ManipulationPlanner(checker, PlannerConfig(time_budget=BENCH_TIME_CAP))
    start_pose = models.ball_pose(models.SECTION5_BALL_START)
    q = grasp_configuration(
        hand, start_pose, planner.surface, eta, object_patches=np.array(patches)
    )
    start = measured_state(checker, start_pose, q)
    lift, turn = SHAPE_MOTIONS[shape]
    goal = pin.SE3(
        pin.exp3(np.array([0.0, 0.0, turn])), models.SECTION5_BALL_START + [0.0, 0.0, lift]
    )
    t0, c0 = time.perf_counter(), time.process_time()
    result = planner.plan(start, goal, sample_period)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if not result.success:
        print(f'\n{shape}: FAILED in {wall:.2f} s: {result.reason}')
        return
    path = result.path
    print(
        f'\n{shape} ({lift * 1e3:.0f} mm, {np.degrees(turn):.0f} deg): {path.method}, '
        f'plan() {wall:.2f} s wall, {cpu:.2f} s CPU (sampling {path.sampling_time:.2f} s), '
        f'{len(path.states)} samples, {len(path.waypoints)} waypoints, quality '
        f'{path.quality[0]:.4f} -> {path.quality[-1]:.4f}'
    )


def report(name: str, rows: list[dict]) -> None:
    ok = [r for r in rows if r['ok']]
    print(f'\n{name}: {len(ok)}/{len(rows)} planned')
    for r in rows:
        if not r['ok']:
            print(f'  seed {r["seed"]}: FAILED in {r["total"]:.2f} s: {r["reason"]}')
    if not ok:
        return
    for key, label in (('total', 'plan() [s]'), ('sampling', '  of which sampling at T0 [s]')):
        values = [r[key] for r in ok]
        print(
            f'  {label:32s} median {statistics.median(values):7.3f}   min '
            f'{min(values):7.3f}   max {max(values):7.3f}'
        )
    search = [r['total'] - r['sampling'] for r in ok]
    print(f'  {"  search (total - sampling) [s]":32s} median {statistics.median(search):7.3f}')
    print(
        f'  method {sorted({r["method"] for r in ok})}, path duration median '
        f'{statistics.median(r["duration"] for r in ok):.2f} s, samples median '
        f'{statistics.median(r["samples"] for r in ok):.0f}, waypoints median '
        f'{statistics.median(r["waypoints"] for r in ok):.0f}, RRT iterations median '
        f'{statistics.median(r["iterations"] for r in ok):.0f}, final quality min '
        f'{min(r["quality"] for r in ok):.4f}'
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=10)
    parser.add_argument('--sample-period', type=float, default=0.002)
    parser.add_argument('--shapes', action='store_true', help='also the other object shapes')
    args = parser.parse_args()
    print(f'§5 lift, 100 mm, T0 = {args.sample_period} s, {args.seeds} seeds')
    report('direct (scene)', run_case('scene', args.seeds, args.sample_period))
    report('obstacle (scene_obstacle)', run_case('scene_obstacle', args.seeds, args.sample_period))
    if args.shapes:
        for shape in SHAPE_MOTIONS:
            run_shape(shape, args.sample_period)


if __name__ == '__main__':
    main()
