"""Benchmark of the exact-cone grasp force optimiser (Problems 1-2, eq. (1)-(4)); prints figures.

Problem: the paper's three-finger grasp (three PCWF contacts 120° apart on the equator of a
ball, radius 5 cm, mass 0.2 kg, mu = 0.5) with a 9 × 12 hand Jacobian, joint loads g_ext and
effort limits eq. (2). Wrenches: gravity plus a random disturbance (seeded).

- cold: each wrench solved from scratch (random wrenches, no warm start);
- warm: a smooth wrench trajectory (the object carried around), each solve warm-started from
  the previous result;
- grasp: the controller's call pattern (cosam_controller.blocks.GraspForceOptimizer): every
  sample a NEW GraspForceProblem from the measured grasp (contacts turning slowly about the
  ball and wobbling, so G and J change a little each step, from fresh writable arrays), warm-
  started from the previous result; timed with and without building the problem;
- CVXPY + Clarabel with the exact second-order cones, the wrench as a cvxpy Parameter so the
  problem is compiled once; we time the full `problem.solve()` call (canonicalisation +
  Clarabel), which is what a caller pays;
- the alternative QP solvers behind the same algorithm.

Run: PYTHONPATH=ros_ws/src/cosam_core:tests .venv/bin/python benchmarks/bench_grasp_forces.py
     [--count N] [--solvers S ...]
"""

import argparse
import dataclasses
import math
import time

import numpy as np

from cosam_core.contact_models import ContactModel
from cosam_core.grasp_forces import SOLVERS, GraspForceProblem, solve_grasp_forces
from cosam_core.grasp_map import contact_frames, grasp_map
from problems import GRAVITY, ball_three_contacts, reference_solve, well_conditioned_jacobian

MASS = 0.2  # [kg]
EFFORT_LIMIT = 0.6  # [N·m]


def benchmark_problem(seed: int = 7):
    """The three-finger ball grasp with J (9 × 12), g_ext and effort limits ±EFFORT_LIMIT."""
    rng = np.random.default_rng(seed)
    J = well_conditioned_jacobian(rng, 9, 12, condition=4.0, length=0.08)
    g_ext = rng.normal(0.0, 0.01, 12)
    return ball_three_contacts(
        mass=MASS,
        mu=0.5,
        J=J,
        g_ext=g_ext,
        tau_lower=np.full(12, -EFFORT_LIMIT),
        tau_upper=np.full(12, EFFORT_LIMIT),
        max_normal_force=20.0,
    )


def random_wrenches(count: int, seed: int = 1) -> np.ndarray:
    """Gravity compensation plus random disturbances: forces ~0.5 N, torques ~5 mN·m."""
    rng = np.random.default_rng(seed)
    base = np.array([0.0, 0.0, MASS * GRAVITY, 0.0, 0.0, 0.0])
    noise = np.concatenate(
        [rng.normal(0.0, 0.5, (count, 3)), rng.normal(0.0, 0.005, (count, 3))], axis=1
    )
    return base + noise


def smooth_wrenches(count: int) -> np.ndarray:
    """Gravity seen from an object tilted and turned slowly (1000 steps ≈ a 10 s motion)."""
    steps = np.arange(count)
    tilt = 0.3 * np.sin(2 * math.pi * steps / count)
    heading = 2 * math.pi * steps / count
    force = (
        MASS
        * GRAVITY
        * np.column_stack(
            [np.sin(tilt) * np.cos(heading), np.sin(tilt) * np.sin(heading), np.cos(tilt)]
        )
    )
    torque = 0.003 * np.column_stack([np.sin(heading), np.cos(heading), np.zeros(count)])
    return np.hstack([force, torque])


def moving_grasps(problem, count: int, seed: int = 3) -> list[dict]:
    """Keyword arguments of GraspForceProblem for a grasp that moves a little every sample.

    The three contacts turn about the ball (one turn in `count` steps) and wobble in
    elevation (±0.05 rad); J is the benchmark Jacobian plus a slowly varying perturbation
    (about 5 % of its size). Every sample gets new, writable arrays, as in the controller.
    """
    rng = np.random.default_rng(seed)
    direction = rng.normal(0.0, 1.0, problem.J.shape)
    direction *= 0.05 * np.linalg.norm(problem.J) / np.linalg.norm(direction)
    models = [ContactModel.PCWF] * 3
    wrenches = smooth_wrenches(count)
    grasps = []
    for step in range(count):
        phase = 2 * math.pi * step / count
        azimuth = np.radians([90.0, 210.0, 330.0]) + phase
        elevation = 0.05 * np.sin(5 * phase + np.array([0.0, 2.0, 4.0]))
        normals = -np.column_stack(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        p_oc, R_oc = contact_frames(-0.05 * normals, normals)
        grasps.append(
            dict(
                F=wrenches[step].copy(),
                G=grasp_map(p_oc, R_oc, models),
                models=models,
                mu=np.full(3, problem.mu[0]),
                J=problem.J + math.sin(3 * phase) * direction,
                g_ext=problem.g_ext.copy(),
                tau_lower=np.full(problem.J.shape[1], -EFFORT_LIMIT),
                tau_upper=np.full(problem.J.shape[1], EFFORT_LIMIT),
                max_normal_force=problem.max_normal_force,
            )
        )
    return grasps


def time_moving_grasp(grasps, solver, checked: int = 50):
    """Per sample: (build + solve times, solve times, feasible count, mean QPs, check text).

    The first `checked` results are compared with CVXPY + Clarabel (tests/problems.py).
    """
    total, solve, feasible, qps = [], [], 0, []
    results = []
    previous = None
    for arguments in grasps:
        start = time.perf_counter()
        problem = GraspForceProblem(**arguments)
        built = time.perf_counter()
        result = solve_grasp_forces(problem, solver=solver, warm_start=previous)
        end = time.perf_counter()
        total.append(end - start)
        solve.append(end - built)
        # As the controller does: warm-start from the last feasible result.
        if result.feasible:
            previous = result
        feasible += result.feasible
        qps.append(result.iterations)
        if len(results) < checked:
            results.append((problem, result))
    errors, verdicts = [], 0
    for problem, result in results:
        status, _, value = reference_solve(problem)
        verdicts += result.feasible != (status == 'optimal')
        if result.feasible and status == 'optimal':
            errors.append(abs(result.objective - value) / abs(value))
    text = (f'{max(errors):.1e}' if errors else 'nan') + (
        f' ({verdicts} verdicts differ)' if verdicts else ''
    )
    return total, solve, feasible, float(np.mean(qps)), text


def summary(times: list[float]) -> tuple[float, float]:
    """(median, p99) in microseconds."""
    micro = np.array(times) * 1e6
    return float(np.median(micro)), float(np.percentile(micro, 99))


def time_ours(problem, wrenches, solver, warm):
    problems = [dataclasses.replace(problem, F=wrench) for wrench in wrenches]
    times, feasible, qps = [], 0, []
    previous = None
    for instance in problems:
        start = time.perf_counter()
        result = solve_grasp_forces(instance, solver=solver, warm_start=previous if warm else None)
        times.append(time.perf_counter() - start)
        previous = result
        feasible += result.feasible
        qps.append(result.iterations)
    return times, feasible, float(np.mean(qps)), problems


def time_cvxpy(problem, wrenches):
    import cvxpy as cp

    x = cp.Variable(9)
    wrench = cp.Parameter(6)
    tau = problem.J.T @ x + problem.g_ext
    constraints = [problem.G @ x == wrench, tau <= problem.tau_upper, tau >= problem.tau_lower]
    constraints += [cp.SOC(problem.mu[i] * x[3 * i + 2], x[3 * i : 3 * i + 2]) for i in range(3)]
    program = cp.Problem(cp.Minimize(cp.sum_squares(x)), constraints)
    times, values = [], []
    for value in wrenches:
        wrench.value = value
        start = time.perf_counter()
        program.solve(solver=cp.CLARABEL)
        times.append(time.perf_counter() - start)
        values.append(program.value if program.status == 'optimal' else math.nan)
    return times, values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--count', type=int, default=1000, help='wrenches per measurement')
    parser.add_argument('--solvers', nargs='*', help='solvers to measure (default: all)')
    args = parser.parse_args()
    problem = benchmark_problem()
    wrenches = random_wrenches(args.count)
    trajectory = smooth_wrenches(args.count)
    grasps = moving_grasps(problem, args.count)
    # Warm up imports and caches.
    time_ours(problem, wrenches[:20], 'daqp', False)

    cvx_times, cvx_values = time_cvxpy(problem, wrenches)
    cvx_median, cvx_p99 = summary(cvx_times)
    print(f'{args.count} wrenches, three PCWF contacts, J 9 x 12, effort limits ±{EFFORT_LIMIT}')
    print(
        f'CVXPY + Clarabel, exact cone, full problem.solve() call: median {cvx_median:.0f} us,'
        f' p99 {cvx_p99:.0f} us'
    )
    print(
        'modes: cold (random wrenches), warm (wrench trajectory, same problem arrays), grasp'
        ' (new problem with new G, J every sample, warm-started; solve only), +prob (the same'
        ' including building the GraspForceProblem)'
    )
    print(
        f'{"solver":<12} {"mode":<5} {"median us":>10} {"p99 us":>9} {"QPs":>5} '
        f'{"feasible":>9} {"max rel obj err":>16} {"x CVXPY":>8}'
    )
    for solver in args.solvers or SOLVERS:
        # The slow (iterative) solvers get fewer wrenches to keep the run short.
        slow = {'osqp': 100, 'highs': 100, 'clarabel': 100, 'proxqp': 200, 'proxsuite': 200}
        count = min(args.count, slow.get(solver, args.count))
        for warm, data in ((False, wrenches[:count]), (True, trajectory[:count])):
            times, feasible, qps, instances = time_ours(problem, data, solver, warm)
            median, p99 = summary(times)
            error = math.nan
            if not warm:
                ours = [solve_grasp_forces(p, solver=solver) for p in instances[:50]]
                errors = [
                    abs(r.objective - v) / abs(v)
                    for r, v in zip(ours, cvx_values[:50], strict=True)
                    if r.feasible and math.isfinite(v)
                ]
                verdicts = sum(
                    r.feasible != math.isfinite(v)
                    for r, v in zip(ours, cvx_values[:50], strict=True)
                )
                error = max(errors) if errors else math.nan
                error_text = f'{error:.1e}' + (
                    f' ({verdicts} verdicts differ)' if verdicts else ''
                )
            else:
                error_text = '-'
            print(
                f'{solver:<12} {"warm" if warm else "cold":<5} {median:>10.0f} {p99:>9.0f} '
                f'{qps:>5.2f} {feasible:>5}/{count:<4} {error_text:>16} '
                f'{cvx_median / median:>7.1f}x'
            )
        total, solve, feasible, qps, check = time_moving_grasp(grasps[:count], solver)
        for mode, times, text in (('grasp', solve, check), ('+prob', total, '-')):
            median, p99 = summary(times)
            print(
                f'{solver:<12} {mode:<5} {median:>10.0f} {p99:>9.0f} {qps:>5.2f} '
                f'{feasible:>5}/{count:<4} {text:>16} {cvx_median / median:>7.1f}x'
            )


if __name__ == '__main__':
    main()
