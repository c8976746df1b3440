"""cosam_planner.inputs in this process: which status of a path a goal acts on, and the readers
of /clock and the sensors existing only while held (no other process, no messages)."""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from cosam_msgs.msg import ManipulationStatus
from cosam_planner.inputs import PlannerInputs, status_of_path
from cosam_ros import topics
import models
from rosutil import next_domain_id

pytestmark = pytest.mark.ros

EXECUTING, SUCCEEDED, ABORTED = (
    ManipulationStatus.EXECUTING,
    ManipulationStatus.SUCCEEDED,
    ManipulationStatus.ABORTED,
)
PARAMS = {
    'object_pose_source': 'estimate',
    'pose_average_window': 0.05,
    'pose_window_timeout': 1.0,
    'measurement_timeout': 10.0,
}


def status(path_id: int, state: int, progress: float = 0.0) -> ManipulationStatus:
    return ManipulationStatus(path_id=path_id, state=state, progress=progress)


def test_the_first_final_status_of_the_path_else_its_newest_is_acted_on():
    running = [status(3, EXECUTING, 0.1), status(3, EXECUTING, 0.2), status(9, SUCCEEDED)]
    assert status_of_path(running, 3, None).progress == 0.2
    final = [status(3, EXECUTING), status(3, ABORTED), status(3, SUCCEEDED), status(3, EXECUTING)]
    assert status_of_path(final, 3, None).state == ABORTED
    # A final one taken before stays; another path's statuses, or none of this one, change
    # nothing; while no path counts (0: holding for a replan) neither does any status.
    pending = status(3, SUCCEEDED)
    assert status_of_path(running, 3, pending) is pending
    other = status(3, EXECUTING, 0.5)
    assert status_of_path([status(9, ABORTED)], 3, other) is other
    assert status_of_path([], 3, None) is None
    assert status_of_path(final, 0, other) is other


@pytest.fixture
def node():
    context = Context()
    rclpy.init(context=context, domain_id=next_domain_id())
    made = Node(
        'planner_inputs',
        context=context,
        parameter_overrides=[Parameter('use_sim_time', value=True)],
    )
    yield made
    made.destroy_node()
    rclpy.try_shutdown(context=context)


def clock_readers(node: Node) -> int:
    return sum(1 for s in node.subscriptions if s.topic_name == topics.CLOCK)


def test_clock_and_sensors_are_subscribed_only_while_held(node):
    assert clock_readers(node) == 1  # rclpy's own (use_sim_time)
    inputs = PlannerInputs(node, PARAMS, models.hand())
    assert clock_readers(node) == 0
    with inputs.clock():
        assert clock_readers(node) == 1
        with inputs.sensors():  # shares the clock reader
            assert clock_readers(node) == 1 and inputs.sensor_readers() == 3
            with inputs.sensors():
                assert inputs.sensor_readers() == 3
        assert clock_readers(node) == 1 and inputs.sensor_readers() == 0
    assert clock_readers(node) == 0
    with inputs.goal_statuses():
        assert [s.topic_name for s in node.subscriptions].count(topics.STATUS) == 1
    assert topics.STATUS not in [s.topic_name for s in node.subscriptions]
    # use_sim_time set again: rclpy subscribes anew, the next hold drops it.
    node.set_parameters([Parameter('use_sim_time', value=False)])
    node.set_parameters([Parameter('use_sim_time', value=True)])
    assert clock_readers(node) == 1
    with inputs.clock():
        assert clock_readers(node) == 1
    assert clock_readers(node) == 0


def test_sim_time_follows_the_stamps_forward_unless_a_clock_reader_is_held(node):
    inputs = PlannerInputs(node, PARAMS, models.hand())
    inputs.advance_to(5_000_000_000)
    assert inputs.now_ns() == 5_000_000_000
    inputs.advance_to(4_000_000_000)  # an older stamp: time does not go back
    assert inputs.now_ns() == 5_000_000_000
    with inputs.clock():  # no /clock message yet: the time seen stays, stamps do not count
        inputs.advance_to(6_000_000_000)
        assert inputs.now_ns() == 5_000_000_000
    inputs.advance_to(6_000_000_000)
    assert inputs.now_ns() == 6_000_000_000
