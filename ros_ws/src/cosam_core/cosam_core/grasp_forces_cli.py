"""`cosam grasp-forces PROBLEM.yaml`: solve one grasp force problem and print it as JSON.

Problems 1-2 of the paper for a problem file (format: `cosam_core.problem_file`), without
ROS. Output: forces per contact in the contact frame and in the object frame, the contact
wrenches G_i x_i, tau = J^T x + g_ext, feasibility, friction margins and the solve time.
Exit codes: 0 feasible, 1 infeasible or solver failure (the JSON says why), 2 bad input
(one line on stderr, no traceback).
"""

import argparse
import json
import math
import re
import sys
from typing import Any, Optional

import numpy as np

from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_forces import OBJECTIVES, SOLVERS, solve_grasp_forces
from cosam_core.problem_file import ProblemFile, load_problem_file

EXIT_FEASIBLE = 0
EXIT_INFEASIBLE = 1
EXIT_BAD_INPUT = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the sub-command's arguments to `parser`."""
    parser.add_argument('problem', help='problem file (YAML), see docs/grasp_forces.md')
    parser.add_argument(
        '--objective', choices=OBJECTIVES, help='override the objective of the file'
    )
    parser.add_argument('--solver', choices=SOLVERS, help='override the solver of the file')
    parser.add_argument('--indent', type=int, default=2, help='JSON indentation (default 2)')


def _finite_or_none(value: float) -> Optional[float]:
    return float(value) if math.isfinite(value) else None


def _list(array: Optional[np.ndarray]) -> Optional[list]:
    if array is None:
        return None
    return [_finite_or_none(v) for v in np.asarray(array, dtype=float).ravel()]


def result_document(loaded: ProblemFile, result) -> dict[str, Any]:
    """The JSON-ready description of a GraspForceResult for a loaded problem file."""
    problem = loaded.problem
    contacts = []
    for index, (model, piece) in enumerate(
        zip(problem.models, problem.contact_slices, strict=True)
    ):
        force = result.x[piece]
        basis = model.wrench_basis
        wrench_contact = basis @ force
        rotation = loaded.R_oc[index]
        contacts.append(
            {
                'index': index,
                'model': model.value,
                'position_m': _list(loaded.p_oc[index]),
                'force_contact_frame': _list(force),
                'force_object_frame_N': _list(rotation @ wrench_contact[:3]),
                'wrench_object_frame': _list(problem.G[:, piece] @ force),
                'friction_margin_N': _finite_or_none(result.margins[index]),
            }
        )
    return {
        'feasible': result.feasible,
        'status': result.status,
        'objective': result.objective_name,
        'objective_value': _finite_or_none(result.objective),
        'smallest_friction_margin_N': _finite_or_none(result.margin),
        'solver': result.solver,
        'solve_time_s': result.solve_time,
        'qp_solves': result.iterations,
        'contacts': contacts,
        'tau': _list(result.tau),
        'wrench': _list(result.wrench),
        'wrench_residual': _finite_or_none(result.wrench_residual),
        'effort_violation': _finite_or_none(result.effort_violation),
    }


def run(args: argparse.Namespace) -> int:
    """Solve the problem file named by args.problem; print JSON; return the exit code."""
    try:
        loaded = load_problem_file(args.problem)
        objective = args.objective or loaded.objective
        solver = args.solver or loaded.solver
        if objective == 'max_margin' and loaded.problem.max_normal_force is None:
            raise InvalidInputError(
                f'{args.problem}: max_normal_force: required by objective max_margin'
            )
        result = solve_grasp_forces(loaded.problem, objective=objective, solver=solver)
    except InvalidInputError as error:
        print(f'cosam grasp-forces: error: {" ".join(str(error).split())}', file=sys.stderr)
        return EXIT_BAD_INPUT
    text = json.dumps(result_document(loaded, result), indent=args.indent, allow_nan=False)
    # Keep each vector on one line.
    text = re.sub(
        r'\[\s+([^\[\]{}]*?)\s+\]',
        lambda match: '[' + ', '.join(p.strip() for p in match.group(1).split(',')) + ']',
        text,
    )
    print(text)
    return EXIT_FEASIBLE if result.feasible else EXIT_INFEASIBLE


def main(argv: Optional[list[str]] = None) -> int:
    """Stand-alone entry point: `python -m cosam_core.grasp_forces_cli PROBLEM.yaml`."""
    parser = argparse.ArgumentParser(
        prog='cosam grasp-forces', description=__doc__.splitlines()[0]
    )
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
