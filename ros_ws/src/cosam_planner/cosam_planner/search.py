"""The path search of Problem 3 (paper §3) over (g_po, α_o), with Definition 1 as validity test.

- Metric and interpolation: `resolution_steps` (how many checks a motion needs) and
  `interpolate_motion` (g_po along the screw of eq. (12), the contacts linearly; on another
  shape than the ball the contacts' changes and interpolation are on the surface,
  `cosam_planner.contacts.ContactSpace`).
- `PathSearch` (a part of `ManipulationPlanner`): the motion check at the resolution, the
  direct attempt (the screw to the goal), RRT-Connect (Kuffner & LaValle) and random
  shortcutting.
- `SearchBudget`: what bounds a plan. The search is bounded in iterations (max_iterations RRT
  iterations over all attempts of a plan, shortcut_iterations, the goal contact sets), so for a
  seed it gives the same path however busy the machine is; the wall clock is only a safety cap
  that aborts a pathological plan (SafetyCapError), never shortens one.
"""

from collections.abc import Callable
from dataclasses import dataclass, field
import math
import time
from typing import TYPE_CHECKING, Optional

import numpy as np
import pinocchio as pin

from cosam_core.screws import screw_motion
from cosam_planner.contacts import ContactSpace
from cosam_planner.feasibility import FeasibilityResult, GraspState

if TYPE_CHECKING:
    from cosam_planner.planning import PlannerConfig


@dataclass
class Node:
    """A tree node: object pose g_po, contacts α_o on the object (k, 2) [rad, chart units],
    IK solution θ [rad], parent index (-1: a root), grasp forces of its check (a warm start),
    the patch of each α_o (None: 0 for all, the ball's)."""

    pose: pin.SE3
    alpha: np.ndarray
    q: np.ndarray
    parent: int = -1
    forces: object = None
    patches: Optional[tuple] = None


class SafetyCapError(Exception):
    """The wall-time safety cap of a plan was reached: the plan is aborted (its message is the
    reason, naming the cap)."""


class PlanStoppedError(Exception):
    """The plan was stopped from outside (its message is why: a canceled goal, a shutdown)."""


def _go_on() -> str:
    return ''


class IterationBudgetError(Exception):
    """The iteration budget (max_iterations) ran out without a path; iterations: done."""

    def __init__(self, message: str, iterations: int):
        super().__init__(message)
        self.iterations = iterations


@dataclass
class SearchBudget:
    """Book-keeping of one plan() call: the wall-time safety caps and what the search did.

    cap: wall time the search may take [s]; sampling_cap: wall time of the whole plan including
    sampling a found path (IK at every knot) [s], so a path found late is still delivered but a
    pathological one (IK failing knot after knot) is not waited for forever; clock: the wall
    clock [s] (time.perf_counter); stop: asked at every tick, '' to go on, else why the plan
    is to stop (PlanStoppedError); start: the clock's reading when the plan began [s]. checks:
    configurations checked; iterations: RRT iterations; failures: count per violated
    constraint kind; last_failure: the last one; sampling_time: spent sampling [s].
    """

    cap: float
    sampling_cap: float = math.inf
    clock: Callable[[], float] = time.perf_counter
    stop: Callable[[], str] = _go_on
    last_failure: str = ''
    checks: int = 0
    iterations: int = 0
    sampling_time: float = 0.0
    failures: dict = field(default_factory=dict)
    start: float = field(init=False)

    def __post_init__(self) -> None:
        self.start = self.clock()

    def elapsed(self) -> float:
        """Wall time since the plan began [s]."""
        return self.clock() - self.start

    def _stop_if_asked(self) -> None:
        why = self.stop()
        if why:
            raise PlanStoppedError(why)

    def tick(self) -> None:
        """Abort (SafetyCapError) if the search has run past its cap; PlanStoppedError if
        asked to stop."""
        self._stop_if_asked()
        if self.elapsed() > self.cap:
            raise SafetyCapError(
                self._cap_reason(
                    f'the wall-time safety cap of {self.cap:g} s (time_budget)',
                    'before the iteration budget ended the search',
                )
            )

    def tick_sampling(self) -> None:
        """Abort (SafetyCapError) if sampling the found path has run past its cap;
        PlanStoppedError if asked to stop."""
        self._stop_if_asked()
        if self.elapsed() > self.sampling_cap:
            raise SafetyCapError(
                self._cap_reason(
                    f'the wall-time safety cap of {self.sampling_cap:g} s for sampling '
                    '(SAMPLING_BUDGETS × time_budget)',
                    'while sampling the path at T0',
                )
            )

    def record(self, result: FeasibilityResult) -> None:
        """Count an infeasible configuration of the search."""
        self.last_failure = str(result)
        self.failures[result.kind] = self.failures.get(result.kind, 0) + 1

    def summary(self) -> str:
        """What the search did, for a reason: checks, iterations, failures and the last one."""
        why = (
            f'; last infeasible configuration: {self.last_failure}' if (self.last_failure) else ''
        )
        return (
            f'{self.checks} configurations checked, {self.iterations} RRT iterations, '
            f'failures by constraint {self.failures}{why}'
        )

    def _cap_reason(self, cap: str, when: str) -> str:
        return f'planning aborted at {cap} {when} ({self.summary()})'


def resolution_steps(
    config: 'PlannerConfig',
    a_pose: pin.SE3,
    a_alpha: np.ndarray,
    b_pose: pin.SE3,
    b_alpha: np.ndarray,
    contact_change: Optional[float] = None,
) -> float:
    """Largest component of the motion a → b in resolution steps [-]: object translation
    / position_resolution, rotation / rotation_resolution, contact change / contact_resolution
    (poses g_po, contacts α_o (k, 2) [rad]; contact_change [rad]: the change when given, e.g.
    `ContactSpace.change` on another shape, else the largest |Δα|)."""
    delta = pin.log6(a_pose.actInv(b_pose)).vector
    linear = np.linalg.norm(b_pose.translation - a_pose.translation)
    if contact_change is None:
        contact_change = float(np.max(np.abs(b_alpha - a_alpha)))
    return max(
        linear / config.position_resolution,
        np.linalg.norm(delta[3:]) / config.rotation_resolution,
        contact_change / config.contact_resolution,
    )


def interpolate_motion(
    a_pose: pin.SE3, a_alpha: np.ndarray, b_pose: pin.SE3, b_alpha: np.ndarray, s: float
) -> tuple[pin.SE3, np.ndarray]:
    """The screw of eq. (12) from a to b (object frame) and linear contacts, at s ∈ [0, 1]."""
    twist = pin.log6(a_pose.actInv(b_pose)).vector
    pose = screw_motion(a_pose, twist, 1.0, s, spatial=False)
    return pose, a_alpha + s * (b_alpha - a_alpha)


def branch(tree: list[Node], index: int) -> list[Node]:
    """Nodes from the tree's root to node index."""
    nodes = []
    while index >= 0:
        nodes.append(tree[index])
        index = tree[index].parent
    return nodes[::-1]


class PathSearch:
    """The search over (g_po, α_o): the direct attempt, RRT-Connect, shortcuts.

    A part of ManipulationPlanner: uses its `config` (PlannerConfig) and `evaluate(pose, alpha,
    q_init, depth, extra_wrench, warm_start=...)` (the configuration at (g_po, α_o) by IK and
    its Definition 1 check). depth: squeeze depth per finger [m]; extra_wrench: added to F
    [N, N·m] or None; budget: the plan's SearchBudget, ticked before every check.
    """

    config: 'PlannerConfig'
    contacts: ContactSpace
    evaluate: Callable[..., tuple[Optional[GraspState], FeasibilityResult]]

    def _steps(self, a_pose, a_alpha, a_patches, b_pose, b_alpha, b_patches) -> float:
        """resolution_steps of the motion a → b, its contact change on the surface."""
        if self.contacts.ball:
            return resolution_steps(self.config, a_pose, a_alpha, b_pose, b_alpha)
        change = self.contacts.change(a_alpha, a_patches, b_alpha, b_patches)
        return resolution_steps(self.config, a_pose, a_alpha, b_pose, b_alpha, change)

    def _interpolate(self, a_pose, a_alpha, a_patches, b_pose, b_alpha, b_patches, s) -> tuple:
        """(g_po, α_o, patches) at s ∈ [0, 1] of a → b: interpolate_motion, the contacts on
        the surface on another shape (`ContactSpace.interpolate`)."""
        pose, alpha = interpolate_motion(a_pose, a_alpha, b_pose, b_alpha, s)
        if self.contacts.ball:
            return pose, alpha, a_patches
        alpha, patches = self.contacts.interpolate(a_alpha, a_patches, b_alpha, b_patches, s)
        return pose, alpha, patches

    def _distance(
        self, a: Node, pose: pin.SE3, alpha: np.ndarray, patches: Optional[tuple] = None
    ) -> float:
        """Weighted distance [resolution steps] for nearest-neighbour queries."""
        c = self.config
        linear = np.linalg.norm(pose.translation - a.pose.translation) / c.position_resolution
        angle = np.linalg.norm(pin.log3(a.pose.rotation.T @ pose.rotation))
        if self.contacts.ball:
            contacts = np.linalg.norm(alpha - a.alpha) / c.contact_resolution
        else:
            change = self.contacts.distance(a.alpha, a.patches, alpha, patches)
            contacts = change / c.contact_resolution
        return math.sqrt(linear**2 + (angle / c.rotation_resolution) ** 2 + contacts**2)

    def _check_motion(
        self,
        start: Node,
        b_pose: pin.SE3,
        b_alpha: np.ndarray,
        depth: np.ndarray,
        extra_wrench,
        budget: SearchBudget,
        partial: bool = False,
        b_patches: Optional[tuple] = None,
    ) -> list[Node]:
        """Check the motion start → b at the resolution; returns the feasible nodes reached
        (all of them up to b, or [] if any is infeasible; with partial, the feasible prefix).
        b_patches: of b's contacts (another shape than the ball)."""
        a = (start.pose, start.alpha, start.patches)
        b = (b_pose, b_alpha, b_patches)
        n = max(1, math.ceil(self._steps(*a, *b) - 1e-9))
        nodes, previous = [], start
        for i in range(1, n + 1):
            budget.tick()
            pose, alpha, patches = self._interpolate(*a, *b, i / n)
            kwargs = {} if self.contacts.ball else {'patches': patches}
            state, result = self.evaluate(
                pose, alpha, previous.q, depth, extra_wrench, warm_start=previous.forces, **kwargs
            )
            budget.checks += 1
            if not result.feasible:
                budget.record(result)
                return nodes if partial else []
            previous = Node(
                pose, alpha, state.joint_positions, forces=result.grasp_forces, patches=patches
            )
            nodes.append(previous)
        return nodes

    def _direct(
        self,
        root: Node,
        goal: Node,
        start_alpha: np.ndarray,
        depth,
        extra_wrench,
        budget: SearchBudget,
    ) -> Optional[list[Node]]:
        """The screw motion to the goal with the contacts moving to the goal contacts; then
        with the contacts held, if those are feasible at the goal. None if both fail."""
        nodes = self._check_motion(
            root, goal.pose, goal.alpha, depth, extra_wrench, budget, b_patches=goal.patches
        )
        if nodes:
            return [root, nodes[-1]]
        if np.allclose(goal.alpha, start_alpha) and goal.patches == root.patches:
            return None
        nodes = self._check_motion(
            root, goal.pose, start_alpha, depth, extra_wrench, budget, b_patches=root.patches
        )
        if nodes:
            return [root, nodes[-1]]
        return None

    # -- RRT-Connect ---------------------------------------------------------------------------

    def _sample_config(
        self,
        root: Node,
        goal: Node,
        rng: np.random.Generator,
    ) -> tuple[pin.SE3, np.ndarray, Optional[tuple]]:
        """A random (g_po, α_o, patches) around the straight start-goal motion."""
        cfg = self.config
        u = rng.uniform()
        p = (1.0 - u) * root.pose.translation + u * goal.pose.translation
        p = p + rng.uniform(-cfg.sampling_margin, cfg.sampling_margin, 3)
        p = np.clip(p, cfg.workspace_min, cfg.workspace_max)
        relative = pin.log3(root.pose.rotation.T @ goal.pose.rotation)
        w = rng.normal(size=3)
        w *= cfg.max_orientation_deviation * rng.uniform() ** (1.0 / 3.0) / np.linalg.norm(w)
        R = root.pose.rotation @ pin.exp3(u * relative) @ pin.exp3(w)
        if self.contacts.ball:
            alpha = root.alpha + u * (goal.alpha - root.alpha)
            alpha = alpha + rng.normal(0.0, cfg.contact_sampling_sigma, alpha.shape)
            alpha[:, 0] = np.clip(
                alpha[:, 0], -cfg.max_contact_latitude_sample, cfg.max_contact_latitude_sample
            )
            return pin.SE3(R, p), alpha, None
        alpha, patches = self.contacts.interpolate(
            root.alpha, root.patches, goal.alpha, goal.patches, u
        )
        alpha, patches = self.contacts.perturbed(
            alpha, patches, rng, cfg.contact_sampling_sigma, cfg.max_contact_latitude_sample
        )
        return pin.SE3(R, p), alpha, patches

    def _extend(
        self,
        tree: list[Node],
        pose: pin.SE3,
        alpha: np.ndarray,
        depth,
        extra_wrench,
        budget: SearchBudget,
        patches: Optional[tuple] = None,
    ) -> tuple[int, bool]:
        """Grow tree one step towards (pose, alpha, patches); returns (new index or -1,
        reached)."""
        distances = [self._distance(node, pose, alpha, patches) for node in tree]
        nearest = int(np.argmin(distances))
        near = tree[nearest]
        steps = self._steps(near.pose, near.alpha, near.patches, pose, alpha, patches)
        reached = steps <= self.config.rrt_step
        if not reached:
            pose, alpha, patches = self._interpolate(
                near.pose,
                near.alpha,
                near.patches,
                pose,
                alpha,
                patches,
                self.config.rrt_step / steps,
            )
        nodes = self._check_motion(
            near, pose, alpha, depth, extra_wrench, budget, b_patches=patches
        )
        if not nodes:
            return -1, False
        node = nodes[-1]
        node.parent = nearest
        tree.append(node)
        return len(tree) - 1, reached

    def _rrt(
        self,
        root: Node,
        goal: Node,
        depth,
        extra_wrench,
        budget: SearchBudget,
        rng: np.random.Generator,
    ) -> list[Node]:
        """RRT-Connect (Kuffner & LaValle) between the start and goal configurations; the
        iterations count in budget (max_iterations over all attempts of a plan): when they run
        out, IterationBudgetError."""
        trees = (
            [Node(root.pose, root.alpha, root.q, forces=root.forces, patches=root.patches)],
            [Node(goal.pose, goal.alpha, goal.q, forces=goal.forces, patches=goal.patches)],
        )
        a, b = 0, 1
        while budget.iterations < self.config.max_iterations:
            budget.iterations += 1
            budget.tick()
            pose, alpha, patches = self._sample_config(root, goal, rng)
            index, _ = self._extend(trees[a], pose, alpha, depth, extra_wrench, budget, patches)
            if index >= 0:
                target = trees[a][index]
                while True:
                    other, reached = self._extend(
                        trees[b],
                        target.pose,
                        target.alpha,
                        depth,
                        extra_wrench,
                        budget,
                        target.patches,
                    )
                    if other < 0:
                        break
                    if reached:
                        path_a = branch(trees[a], index)
                        path_b = branch(trees[b], other)
                        # The two meet at the same configuration: drop one copy.
                        path = path_a + path_b[::-1][1:]
                        if a == 1:
                            path = path[::-1]
                        return path
            a, b = b, a
        raise IterationBudgetError(
            f'no feasible path found in {self.config.max_iterations} RRT iterations (the '
            f'iteration budget, max_iterations; {budget.summary()})',
            budget.iterations,
        )

    def _shortcut(
        self, path: list[Node], depth, extra_wrench, budget: SearchBudget, rng: np.random.Generator
    ) -> list[Node]:
        """Random shortcutting: replace a sub-path by the direct motion when it is feasible
        (shortcut_iterations attempts; the safety cap aborts the plan, it never cuts the
        shortcutting short, so the path does not depend on the machine's speed)."""
        path = list(path)
        for _ in range(self.config.shortcut_iterations):
            if len(path) <= 2:
                break
            budget.tick()
            i, j = sorted(rng.choice(len(path), size=2, replace=False))
            if j - i < 2:
                continue
            nodes = self._check_motion(
                path[i],
                path[j].pose,
                path[j].alpha,
                depth,
                extra_wrench,
                budget,
                b_patches=path[j].patches,
            )
            if nodes:
                path = path[: i + 1] + path[j:]
        return path
