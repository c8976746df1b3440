"""The QP solver backends: one function per backend, one contract.

Every backend solves ``min ½ z'Pz + q'z  s.t.  C z <= d, A z = b`` and returns
``(z, y, lam, status)`` with the duals in the qpsolvers convention
(``P z + q + C' lam + A' y = 0``, ``lam >= 0``), or ``z = None`` and a status saying why.
No backend raises: a solver failure must never take the caller down.

- `_solve_qp`: the dispatcher, and the backends reached through qpsolvers (daqp, quadprog,
  proxqp, osqp, clarabel, highs) with their tolerances from `SolverTolerances`;
- `_solve_daqp` / `_solve_daqp_rows`: DAQP through its own API ('daqp-direct'), the call
  qpsolvers makes without its per-call problem checks; `_solve_daqp_rows` takes DAQP's
  stacked ``lower <= rows z <= upper`` form, which the refinement loop fills in place;
- `_solve_proxsuite`: ProxQP dense used directly, so that eps_primal_inf can be set.
"""

import ctypes
from typing import Optional
import warnings

import daqp
import numpy as np

from cosam_core.grasp_forces.tolerances import SolverTolerances

# Solvers reached through qpsolvers, plus 'proxsuite' (proxsuite.proxqp.dense used directly).
QPSOLVERS_SOLVERS = ('daqp', 'quadprog', 'proxqp', 'osqp', 'clarabel', 'highs')
SOLVERS = QPSOLVERS_SOLVERS + ('proxsuite', 'daqp-direct')
# Fastest solver that was always right in benchmarks/bench_grasp_forces.py (docs/benchmarks.md):
# DAQP through its own API; 'daqp' (through qpsolvers) gives the same answers ~20 µs slower.
DEFAULT_SOLVER = 'daqp-direct'
# Solvers with exact (active-set) constraint satisfaction; the others get eps_abs.
ACTIVE_SET_SOLVERS = ('daqp', 'daqp-direct', 'quadprog')

# DAQP's constraint sense flag of an equality row (its API's IMMUTABLE | ACTIVE bits).
DAQP_EQUALITY_SENSE = 5
# DAQP's lower bound of a one-sided row C z <= d (it treats |bounds| >= 1e30 as infinite).
DAQP_NO_LOWER_BOUND = -1e30
# The dtype of DAQP's constraint senses (C int), made once: numpy's conversion of a ctypes
# type costs ~8 µs at every np.zeros(..., dtype=ctypes.c_int), against 0.5 µs with this.
DAQP_SENSE_DTYPE = np.dtype(ctypes.c_int)
# ProxSuite's lower bound of a one-sided row C z <= d: far below any row of the normalised QP.
PROXSUITE_NO_LOWER_BOUND = -1e20
# Floor of Clarabel's relative duality gap tolerance (eps_rel defaults to 0).
CLARABEL_MIN_GAP_RTOL = 1e-12
# OSQP (ADMM) takes many cheap iterations: its cap is this multiple of max_solver_iterations.
OSQP_ITERATION_FACTOR = 100


def _solve_qp(
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray,
    d: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    solver: str,
    tolerances: SolverTolerances,
    initvals: Optional[np.ndarray],
):
    """min ½ z'Pz + q'z, C z <= d, A z = b; returns (z, y, lam, status), z None on failure.

    Duals follow qpsolvers: P z + q + C' lam + A' y = 0, lam >= 0. Never raises.
    """
    try:
        if solver == 'proxsuite':
            return _solve_proxsuite(P, q, C, d, A, b, tolerances, initvals)
        if solver == 'daqp-direct':
            return _solve_daqp(P, q, C, d, A, b, tolerances, initvals)

        options: dict = {}
        if solver == 'daqp':
            options = {'primal_tol': tolerances.daqp_tol, 'dual_tol': tolerances.daqp_tol}
        elif solver in ('proxqp', 'osqp'):
            options = {
                'eps_abs': tolerances.eps_abs,
                'eps_rel': tolerances.eps_rel,
                'max_iter': tolerances.max_solver_iterations,
            }
            if solver == 'osqp':
                options.update(
                    polish=True,
                    max_iter=OSQP_ITERATION_FACTOR * tolerances.max_solver_iterations,
                )
        elif solver == 'clarabel':
            options = {
                'tol_feas': tolerances.eps_abs,
                'tol_gap_abs': tolerances.eps_abs,
                'tol_gap_rel': max(tolerances.eps_rel, CLARABEL_MIN_GAP_RTOL),
            }
        elif solver == 'highs':
            options = {
                'primal_feasibility_tolerance': tolerances.eps_abs,
                'dual_feasibility_tolerance': tolerances.eps_abs,
            }
        # Imported here, not with the module: qpsolvers loads scipy.sparse and every solver
        # it finds (about 0.5 s), and the default backend (DAQP's own API) needs none of it.
        import qpsolvers

        problem = qpsolvers.Problem(
            P,
            q,
            C if C.shape[0] else None,
            d if d.size else None,
            A if A.shape[0] else None,
            b if b.size else None,
        )
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            solution = qpsolvers.solve_problem(
                problem,
                solver=solver,
                initvals=initvals if solver == 'daqp' else None,
                **options,
            )
        if not solution.found or solution.x is None or not np.isfinite(solution.x).all():
            return None, None, None, f'{solver} found no solution (infeasible or failed)'
        y = np.zeros(b.size) if solution.y is None or not b.size else solution.y
        lam = np.zeros(d.size) if solution.z is None or not d.size else solution.z
        return np.asarray(solution.x, dtype=float), y, lam, 'solved'
    except Exception as error:  # a solver must never take the caller down
        return None, None, None, f'{solver} raised {type(error).__name__}: {error}'


def _solve_daqp(P, q, C, d, A, b, tolerances, initvals):
    """DAQP through its own API: the call qpsolvers makes, without its problem checks."""
    n_in, n_eq = d.size, b.size
    rows = np.empty((n_in + n_eq, q.size))
    rows[:n_in] = C
    rows[n_in:] = A
    upper = np.concatenate([d, b])
    lower = np.concatenate([np.full(n_in, DAQP_NO_LOWER_BOUND), b])
    sense = np.zeros(n_in + n_eq, dtype=DAQP_SENSE_DTYPE)
    sense[n_in:] = DAQP_EQUALITY_SENSE
    return _solve_daqp_rows(P, q, rows, upper, lower, sense, n_in, tolerances, initvals)


def _solve_daqp_rows(P, q, rows, upper, lower, sense, n_in, tolerances, initvals):
    """DAQP on lower <= rows z <= upper, rows n_in: equalities (DAQP_EQUALITY_SENSE).

    Returns (z, y, lam, status) as _solve_qp. Never raises.
    """
    try:
        x, _, exitflag, info = daqp.solve(
            P,
            q,
            rows,
            upper,
            lower,
            sense,
            primal_start=initvals,
            primal_tol=tolerances.daqp_tol,
            dual_tol=tolerances.daqp_tol,
        )
    except Exception as error:  # a solver must never take the caller down
        return None, None, None, f'daqp raised {type(error).__name__}: {error}'
    if exitflag <= 0 or not np.isfinite(x).all():
        return None, None, None, f'daqp exit flag {exitflag} (infeasible or failed)'
    lam = info['lam']
    return np.asarray(x, dtype=float), lam[n_in:], lam[:n_in], 'solved'


def _solve_proxsuite(P, q, C, d, A, b, tolerances, initvals):
    """ProxQP dense used directly, with eps_primal_inf set (qpsolvers cannot pass it)."""
    from proxsuite import proxqp

    qp = proxqp.dense.QP(q.size, A.shape[0], C.shape[0])
    qp.settings.eps_abs = tolerances.eps_abs
    qp.settings.eps_rel = tolerances.eps_rel
    qp.settings.eps_primal_inf = tolerances.eps_primal_inf
    # Its default 10000 iterations can take ~1 s on a stalled QP; fail fast instead.
    qp.settings.max_iter = tolerances.max_solver_iterations
    qp.settings.verbose = False
    # Cold starts only: WARM_START_WITH_PREVIOUS_RESULT is unsafe in 0.8.0, and a primal-only
    # WARM_START guess made it report false infeasibility on refined QPs in our tests.
    qp.settings.initial_guess = proxqp.InitialGuess.NO_INITIAL_GUESS
    lower = np.full(d.size, PROXSUITE_NO_LOWER_BOUND)
    qp.init(
        P,
        q,
        A if A.shape[0] else None,
        b if b.size else None,
        C if C.shape[0] else None,
        lower if d.size else None,
        d if d.size else None,
    )
    qp.solve()
    status = qp.results.info.status
    if status != proxqp.QPSolverOutput.PROXQP_SOLVED:
        return None, None, None, f'proxsuite status {status.name}'
    y = np.array(qp.results.y, dtype=float) if b.size else np.zeros(0)
    # l <= C z <= u with l = -inf: its dual is already the multiplier of C z <= d.
    lam = np.array(qp.results.z, dtype=float) if d.size else np.zeros(0)
    return np.array(qp.results.x, dtype=float), y, lam, 'solved'
