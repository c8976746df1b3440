"""The planner node: the Manipulate action and goal poses to feasible GraspPaths (paper §3).

* Goals: the action `Manipulate` on topics.MANIPULATE_ACTION, or a bare PoseStamped on
  topics.GOAL_POSE (a GUI click; sent to this node's own action server with the default
  speeds, so both run the same way). A new goal preempts the running one.
* Bad goals (NaN or infinite values, a zero or clearly non-unit quaternion, a frame other than
  'world', a duration < 0 or > 1 h) end at once with INVALID_GOAL; a goal outside the
  workspace, in collision, out of the fingers' reach or with no path within the planning
  budget with UNREACHABLE; both with a reason, and no path is published, so the controller
  keeps holding.
* Current state: the object pose of `object_pose_source`: /object/pose_estimate (the
  controller's object state estimate, `estimate`) or /object/pose (vision, `camera`), the
  mean of the poses of pose_average_window (so camera noise does not enter the plan),
  /hand/joint_states, /hand/contacts (all fingers must touch); η is read off the fingertip
  poses so that closure (8) holds exactly. The three and /clock are subscribed only while a
  plan, a replan or a hold path needs them (cosam_planner.inputs: readers made after the
  request, so the start is a sample at or after it; what a measurement waits for).
* Paths: a GraspPath, latched on topics.PATH, path_id increasing; start_time = now (sim time,
  /clock read since the measurement) + start_lead rounded up to a sample; its first
  configuration is the measured one.
* Execution: /cosam/status (ManipulationStatus from the controller) of the path is relayed as
  action feedback, the newest every feedback_period; every status since the last look is
  examined, so a final one is never missed (the first final one of the path ends the goal);
  SUCCEEDED ends the goal with success, ABORTED or SAFE_HOLD with ABORTED;
  no final status status_timeout after the path's end (sim time: the statuses' stamps, or
  /clock once the controller has sent none for CLOCK_AFTER_SILENCE) also aborts, and so does
  no status at all for controller_silence_timeout (wall time: a hung node stalls a lockstep
  simulation's clock too), after publishing a hold path.
* Cancel (and preemption): a hold path (the current measured configuration) is published.
* Obstacles: visualization_msgs/MarkerArray on topics.OBSTACLES (frame 'world'; CUBE, SPHERE,
  CYLINDER; ADD/MODIFY by (ns, id), DELETE, DELETEALL; lifetime ignored: an obstacle stays
  until deleted). When they change while a path runs, the samples ahead are re-checked; if
  one collides, a hold path is published and a new path planned from the measured state.
* Model: the object and the grasp limits of Definition 1 are the shared model (`model_file`,
  cosam_ros.model), the controller's own, of any shape (cosam_planner.planning); a node heard
  with another model makes every goal end ABORTED with the mismatch as the reason. Each
  configuration of a GraspPath names the object patch whose chart each α_o is in.
* Load: nothing of the 1/T0 streams reaches the executor, and while a path runs the only one
  delivered at all is /cosam/status. A message the executor takes costs far more than its use
  here (measured with a bare node, 500 Hz of /clock alone: 85 % of a core on this
  multi-threaded executor, 32 % single-threaded, 14 % on FastSubscriptionExecutor), and even
  a reader the executor never runs costs its DDS delivery (/clock alone at 500 Hz: 2.4 % of a
  core, benchmarks/bench_planner_idle.py). So the sensors and /clock are subscribed only to
  measure, /cosam/status only while a goal runs, in a callback group the executor never runs
  (cosam_planner.inputs). A goal pose goes through an action client made for it (a client
  kept would take every feedback of every goal). The executor stays multi-threaded: a goal
  runs in the action's execute callback (planning, then relaying its status until the end)
  while cancel requests, newer goals, obstacles and parameter services are served;
  FastSubscriptionExecutor, which ignores callback groups, would take the on-demand readers.
"""

import contextlib
from dataclasses import dataclass, field
import threading
import time
from typing import Optional

from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import (
    MutuallyExclusiveCallbackGroup,
    ReentrantCallbackGroup,
)
from rclpy.node import Node
from rclpy.time import Time
from visualization_msgs.msg import Marker, MarkerArray

from cosam_core.exceptions import CosamError, InvalidInputError
from cosam_core.hand_model import load_hand_model
from cosam_msgs.action import Manipulate
from cosam_msgs.msg import GraspPath, ManipulationStatus
from cosam_planner.feasibility import (
    CollisionScene,
    FeasibilityChecker,
    FeasibilityConfig,
)
from cosam_planner.inputs import FINAL_STATES, PlannerInputs, status_of_path
from cosam_planner.messages import configuration_message, obstacle_from_marker
from cosam_planner.parameters import PARAMETERS
from cosam_planner.planning import (
    INVALID_GOAL,
    STOPPED,
    ManipulationPlanner,
    PlannedPath,
    PlannerConfig,
    check_goal,
)
from cosam_ros import topics
from cosam_ros.conversions import NANOSECONDS
from cosam_ros.main import DrainingMultiThreadedExecutor, run
from cosam_ros.model import ModelAgreement, declare_model
from cosam_ros.parameters import ParameterError, declare_parameters

# How long shutdown waits for callbacks already running [s, wall].
_SHUTDOWN_DRAIN = 1.0
# A running goal whose controller sent no status for this long reads sim time from /clock
# (status_timeout) until a status comes again [s, wall].
CLOCK_AFTER_SILENCE = 1.0
# How long a goal pose's action client waits to see this node's action server [s, wall].
_SELF_CLIENT_WAIT = 5.0
# Executor threads: a running goal, a newer one waiting for it, the action's services and the
# obstacles at once.
_THREADS = 4
# The reason of a goal ended because the planner stops.
SHUTTING_DOWN = 'planner shutting down'


@dataclass
class _Execution:
    """One goal being planned or executed."""

    goal_handle: object
    event: threading.Event = field(default_factory=threading.Event)
    preempted: bool = False
    path_id: int = 0  # the path whose status ends the goal (0: none)
    path: Optional[PlannedPath] = None
    start_ns: int = 0  # sim time of the path's first sample [ns]
    scene_version: int = 0
    status: Optional[ManipulationStatus] = None


class PlannerNode(Node):
    """Manipulate action server and path publisher (see the module docstring)."""

    def __init__(self):
        super().__init__('planner')
        p = declare_parameters(self, PARAMETERS)
        self.params = p
        self.model = declare_model(self)
        self.period_ns = int(round(p['control_period'] * NANOSECONDS))
        self.hand = load_hand_model()
        self.feasibility = FeasibilityConfig(
            model=self.model,
            closure_tolerance=p['closure_tolerance'],
            max_contact_latitude=p['max_contact_latitude'],
            max_tip_contact_angle=p['max_tip_contact_angle'],
        )
        if np.any(np.array(p['workspace_min']) >= np.array(p['workspace_max'])):
            raise ParameterError('workspace_min must be below workspace_max')
        self.planner_config = PlannerConfig(
            max_linear_speed=p['max_linear_speed'],
            max_angular_speed=p['max_angular_speed'],
            max_contact_speed=p['max_contact_speed'],
            joint_speed_fraction=p['joint_speed_fraction'],
            acceleration_time=p['acceleration_time'],
            position_resolution=p['position_resolution'],
            rotation_resolution=p['rotation_resolution'],
            contact_resolution=p['contact_resolution'],
            time_budget=p['planning_time_budget'],
            max_iterations=p['max_iterations'],
            shortcut_iterations=p['shortcut_iterations'],
            workspace_min=tuple(p['workspace_min']),
            workspace_max=tuple(p['workspace_max']),
            sampling_margin=p['sampling_margin'],
            ik_stride=p['ik_stride'],
            verify_stride=p['verify_stride'],
            seed=p['seed'],
        )
        self.scene = CollisionScene(
            p['scene'], object_model=self.model.object, clearance=p['collision_clearance']
        )
        self.scene_version = 0
        self.obstacles: dict = {}
        self.planner = ManipulationPlanner(
            FeasibilityChecker(self.hand, self.scene, self.feasibility), self.planner_config
        )
        self.next_path_id = 1
        self.model_agreement = ModelAgreement(self, self.model)
        self._lock = threading.Lock()  # node state below
        # The planner, and the sensor and status readers (one plan, check or goal at a time).
        self._planning_lock = threading.Lock()
        self._active: Optional[_Execution] = None
        # The 1/T0 streams, each read only while needed (cosam_planner.inputs).
        self.inputs = PlannerInputs(self, p, self.hand)

        obstacles = MutuallyExclusiveCallbackGroup()
        goals = self._goals = ReentrantCallbackGroup()
        self.path_pub = self.create_publisher(GraspPath, topics.PATH, topics.LATCHED_QOS)
        self.create_subscription(
            MarkerArray,
            topics.OBSTACLES,
            self._on_obstacles,
            topics.LATCHED_QOS,
            callback_group=obstacles,
        )
        self.create_subscription(
            PoseStamped,
            topics.GOAL_POSE,
            self._on_goal_pose,
            topics.COMMAND_QOS,
            callback_group=goals,
        )
        self.action_server = ActionServer(
            self,
            Manipulate,
            topics.MANIPULATE_ACTION,
            self._execute,
            callback_group=goals,
            goal_callback=self._on_goal_request,
            cancel_callback=lambda _: CancelResponse.ACCEPT,
        )
        self.get_logger().info(
            f'planning on {p["scene"]}, T0 = {p["control_period"]} s, budget '
            f'{p["planning_time_budget"]} s; goals on {topics.MANIPULATE_ACTION} and '
            f'{topics.GOAL_POSE}'
        )

    # -- inputs ------------------------------------------------------------------------------

    def _on_goal_request(self, _goal) -> GoalResponse:
        # The action server stamps the acceptance with the node's clock: the newest sim time
        # seen (no /clock reader while nothing is measured).
        self.inputs.now_ns()
        return GoalResponse.ACCEPT

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        """Send the pose to this node's action server, through a client made for the goal and
        destroyed with its result: one kept would take every feedback of every goal."""
        client = ActionClient(
            self, Manipulate, topics.MANIPULATE_ACTION, callback_group=self._goals
        )
        if not client.wait_for_server(timeout_sec=_SELF_CLIENT_WAIT):
            self.get_logger().warn('goal pose dropped: the action server is not ready yet')
            client.destroy()
            return
        future = client.send_goal_async(Manipulate.Goal(target_pose=msg))
        future.add_done_callback(lambda f: self._on_self_goal_sent(client, f))

    def _on_self_goal_sent(self, client: ActionClient, future) -> None:
        handle = future.result()
        if handle is None or not handle.accepted:
            client.destroy()
            return

        def done(result_future) -> None:
            result = result_future.result().result
            self.get_logger().info(f'goal pose done: code {result.code}, {result.reason}')
            client.destroy()

        handle.get_result_async().add_done_callback(done)

    def _on_obstacles(self, msg: MarkerArray) -> None:
        obstacles = dict(self.obstacles)
        for marker in msg.markers:
            key = (marker.ns, marker.id)
            if marker.action == Marker.DELETEALL:
                obstacles.clear()
            elif marker.action == Marker.DELETE:
                obstacles.pop(key, None)
            elif marker.action == Marker.ADD:
                try:
                    obstacles[key] = obstacle_from_marker(marker)
                except (InvalidInputError, ValueError) as error:
                    self.get_logger().warn(f'obstacle {marker.ns}/{marker.id} ignored: {error}')
            else:
                self.get_logger().warn(
                    f'obstacle {marker.ns}/{marker.id}: unknown action {marker.action}'
                )
        try:
            scene = self.scene.with_obstacles(list(obstacles.values()))
        except (CosamError, ValueError) as error:
            self.get_logger().error(f'obstacles rejected: {error}')
            return
        with self._lock:
            self.obstacles = obstacles
            self.scene = scene
            self.scene_version += 1
            if self._active is not None:
                self._active.event.set()
        self.get_logger().info(f'{len(obstacles)} run-time obstacles')

    # -- paths -------------------------------------------------------------------------------

    def _publish(
        self, path: PlannedPath, execution: Optional[_Execution] = None
    ) -> tuple[int, int]:
        """Publish path as a GraspPath; returns (path_id, start time [ns, sim]). The path of
        `execution` is registered before it goes out, so no status of it can come first."""
        lead = self.inputs.now_ns() + int(self.params['start_lead'] * NANOSECONDS)
        start_ns = -(-lead // self.period_ns) * self.period_ns
        with self._lock:
            path_id = self.next_path_id
            self.next_path_id += 1
            if execution is not None:
                execution.path, execution.start_ns = path, start_ns
                execution.path_id, execution.status = path_id, None
        msg = GraspPath(
            path_id=path_id,
            sample_period=path.sample_period,
            contacts_free=self.params['contacts_free'],
            joint_names=list(self.hand.joint_names),
        )
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = topics.WORLD_FRAME
        msg.start_time = Time(nanoseconds=start_ns).to_msg()
        msg.configurations = [configuration_message(s) for s in path.states]
        self.path_pub.publish(msg)
        self.get_logger().info(
            f'path {path_id}: {path.method}, {len(path.states)} samples, '
            f'{path.duration:.2f} s from t = {start_ns / NANOSECONDS:.3f} s'
        )
        return path_id, start_ns

    def _hold(self) -> None:
        """Publish a hold path at the measured configuration (the hand keeps its grasp), on
        the clock of the measurement."""
        with self.inputs.sensors():
            state, _ = self.inputs.wait_measured(self.planner.checker)
            if state is None:
                return
            self._publish(self.planner.hold_path(state, self.params['control_period']))

    def _use_current_scene(self, execution: _Execution) -> None:
        with self._lock:
            scene, version = self.scene, self.scene_version
        self.planner.checker.set_scene(scene)
        execution.scene_version = version

    # -- goals -------------------------------------------------------------------------------

    def _execute(self, goal_handle) -> Manipulate.Result:
        execution = _Execution(goal_handle)
        with self._lock:
            previous = self._active
            if previous is not None:
                previous.preempted = True
                previous.event.set()
            self._active = execution
        with self._planning_lock, self.inputs.goal_statuses():
            try:
                return self._run(execution)
            except RuntimeError:
                # Ctrl-C mid-goal: the context shut down under the goal's feedback or result
                # (rclpy's RCLError, "publisher is invalid"); the goal ends with the process.
                if rclpy.ok(context=self.context):
                    raise
                if goal_handle.is_active:
                    # Ended here, so rclpy does not end it again ('Goal state not set'), whose
                    # status publish would fail the same way; the local state changes first.
                    with contextlib.suppress(RuntimeError):
                        goal_handle.abort()
                return Manipulate.Result(
                    code=Manipulate.Result.ABORTED, success=False, reason=SHUTTING_DOWN
                )
            finally:
                with self._lock:
                    if self._active is execution:
                        self._active = None

    def _end(
        self,
        execution: _Execution,
        code: int,
        reason: str,
        status: Optional[ManipulationStatus] = None,
    ) -> Manipulate.Result:
        result = Manipulate.Result(
            code=code, success=code == Manipulate.Result.SUCCEEDED, reason=reason
        )
        if status is not None:
            result.position_error = status.position_error
            result.orientation_error = status.orientation_error
            result.grasp_quality = status.grasp_quality
        handle = execution.goal_handle
        if code == Manipulate.Result.SUCCEEDED:
            handle.succeed()
        elif code == Manipulate.Result.CANCELED:
            handle.canceled()
        else:
            handle.abort()
        if result.success:
            self.get_logger().info(f'goal succeeded: {reason}')
        else:
            self.get_logger().warn(f'goal ended with code {code}: {reason}')
        return result

    def _plan(self, execution: _Execution, goal_pose, request: Manipulate.Goal):
        """Plan from the measured configuration; returns (PlanResult or None, reason)."""
        self._use_current_scene(execution)
        start, why = self.inputs.wait_measured(self.planner.checker)
        if start is None:
            return None, why
        plan = self.planner.plan(
            start,
            goal_pose,
            self.params['control_period'],
            request.duration,
            request.max_linear_speed,
            request.max_angular_speed,
            stop=lambda: self._stop_reason(execution),
        )
        return plan, ''

    def _stop_reason(self, execution: _Execution) -> str:
        """Why a plan under way is to stop ('' to go on): a shutdown (Ctrl-C), a cancel, a newer
        goal; asked by the search between configurations, so none waits for the search."""
        if not rclpy.ok(context=self.context):
            return 'planner shutting down'
        if execution.goal_handle.is_cancel_requested:
            return 'canceled while planning'
        if execution.preempted:
            return 'preempted by a newer goal'
        return ''

    def _run(self, execution: _Execution) -> Manipulate.Result:
        request = execution.goal_handle.request
        Result = Manipulate.Result
        if execution.preempted:
            return self._end(execution, Result.ABORTED, 'preempted by a newer goal')
        target = request.target_pose
        o, p = target.pose.orientation, target.pose.position
        goal_pose, reason = check_goal(
            np.array([p.x, p.y, p.z]),
            np.array([o.x, o.y, o.z, o.w]),
            target.header.frame_id,
            request.duration,
            request.max_linear_speed,
            request.max_angular_speed,
        )
        if goal_pose is None:
            return self._end(execution, Result.INVALID_GOAL, reason)
        if self.model_agreement.mismatch:
            return self._end(
                execution, Result.ABORTED, f'refused: {self.model_agreement.mismatch}'
            )
        with self.inputs.clock():  # from the measurement to the path's start time
            plan, why = self._plan(execution, goal_pose, request)
            if plan is None:
                return self._end(execution, Result.ABORTED, why)
            if plan.status == STOPPED:
                canceled = execution.goal_handle.is_cancel_requested
                return self._end(
                    execution, Result.CANCELED if canceled else Result.ABORTED, plan.reason
                )
            if not plan.success:
                code = Result.INVALID_GOAL if plan.status == INVALID_GOAL else Result.UNREACHABLE
                return self._end(execution, code, plan.reason)
            self._start(execution, plan.path)
        return self._monitor(execution, goal_pose, request)

    def _start(self, execution: _Execution, path: PlannedPath) -> None:
        self._publish(path, execution)

    def _take_statuses(self, execution: _Execution) -> bool:
        """Take the statuses that came since the last take; of the goal's path, the first final
        one, else the newest, becomes `execution.status`. True if any came."""
        statuses = self.inputs.take_statuses()
        if statuses:
            with self._lock:
                execution.status = status_of_path(statuses, execution.path_id, execution.status)
        return bool(statuses)

    def _monitor(self, execution: _Execution, goal_pose, request) -> Manipulate.Result:
        """Relay the controller's status of the path until it ends (see the module doc); sim
        time from the statuses' stamps, from /clock while none come."""
        with contextlib.ExitStack() as clock:  # a /clock reader while the controller is silent
            return self._relay(execution, goal_pose, request, clock)

    def _relay(
        self, execution: _Execution, goal_pose, request, clock: contextlib.ExitStack
    ) -> Manipulate.Result:
        Result = Manipulate.Result
        clock_held = False
        handle = execution.goal_handle
        last_feedback = None
        silence_timeout = self.params['controller_silence_timeout']
        monitor_start = time.monotonic()
        while rclpy.ok(context=self.context):
            execution.event.wait(self.params['feedback_period'])
            execution.event.clear()
            if handle.is_cancel_requested:
                self._hold()
                return self._end(execution, Result.CANCELED, 'canceled: holding the object')
            if execution.preempted:
                self._hold()
                return self._end(execution, Result.ABORTED, 'preempted by a newer goal')
            came = self._take_statuses(execution)
            silent = time.monotonic() - max(self.inputs.last_status_wall, monitor_start)
            if came and clock_held:
                clock.close()
                clock_held = False
            elif silent >= CLOCK_AFTER_SILENCE and not clock_held:
                clock.enter_context(self.inputs.clock())
                clock_held = True
            with self._lock:
                status = execution.status
                changed = self.scene_version != execution.scene_version
            if status is not None and status is not last_feedback:
                last_feedback = status
                handle.publish_feedback(
                    Manipulate.Feedback(
                        progress=status.progress,
                        position_error=status.position_error,
                        orientation_error=status.orientation_error,
                        grasp_quality=status.grasp_quality,
                        friction_margin=status.friction_margin,
                    )
                )
                if status.state == ManipulationStatus.SUCCEEDED:
                    return self._end(execution, Result.SUCCEEDED, status.reason, status)
                if status.state in FINAL_STATES:
                    return self._end(
                        execution,
                        Result.ABORTED,
                        f'controller stopped path {status.path_id}: {status.reason}',
                        status,
                    )
            if changed:
                ended = self._replan_if_blocked(execution, goal_pose, request)
                if ended is not None:
                    return ended
                self._take_statuses(execution)  # those of the check and replan, for the silence
            silence = time.monotonic() - max(self.inputs.last_status_wall, monitor_start)
            if silence > silence_timeout:
                self._hold()
                return self._end(
                    execution,
                    Result.ABORTED,
                    f'the controller stopped answering: no status for '
                    f'{silence_timeout:g} s (wall); holding',
                    status,
                )
            end_ns = execution.start_ns + int(round(execution.path.duration * NANOSECONDS))
            if self.inputs.now_ns() > end_ns + int(self.params['status_timeout'] * NANOSECONDS):
                self._hold()
                return self._end(
                    execution,
                    Result.ABORTED,
                    f'no final status of path {execution.path_id} from the '
                    f'controller {self.params["status_timeout"]} s after its end',
                    status,
                )
        return self._end(execution, Result.ABORTED, SHUTTING_DOWN)

    def _replan_if_blocked(
        self, execution: _Execution, goal_pose, request
    ) -> Optional[Manipulate.Result]:
        """After an obstacle change: check the path ahead; if blocked, hold and replan."""
        self._use_current_scene(execution)
        k_now = max(0, (self.inputs.now_ns() - execution.start_ns) // self.period_ns)
        blocked = self.planner.first_infeasible(
            execution.path.states, int(k_now), self.params['replan_check_stride']
        )
        if blocked is None:
            return None
        k, why = blocked
        self.get_logger().warn(
            f'path {execution.path_id} blocked at sample {k}: {why}; holding and replanning'
        )
        with self._lock:
            execution.path_id = 0  # statuses of the old path and the hold path do not count
        with self.inputs.sensors():  # one subscription for both measurements and the paths
            self._hold()
            plan, reason = self._plan(execution, goal_pose, request)
            if plan is not None and plan.success:
                self._start(execution, plan.path)
                return None
        reason = reason or plan.reason
        return self._end(
            execution,
            Manipulate.Result.UNREACHABLE,
            f'obstacles block the path ({why}) and replanning failed: {reason}',
        )


def main(args=None):
    run(
        PlannerNode,
        'planner',
        args,
        lambda: DrainingMultiThreadedExecutor(num_threads=_THREADS, drain_timeout=_SHUTDOWN_DRAIN),
    )


if __name__ == '__main__':
    main()
