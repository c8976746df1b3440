"""A controller that computes nothing: the floor of the graph's cost under rclpy.

It subscribes to what the controller takes every sample (joint states, tactile contacts, the
camera frame, on the same QoS and executor as the composed controller) and answers the joint
states of sample k with a joint command stamped k that holds the measured positions. Run by
`bench_graph.py --layouts relay`; what the composed controller costs above this is its blocks
and their messages.
"""

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from cosam_msgs.msg import ContactArray
from cosam_ros import topics
from cosam_ros.main import run


class RelayController(Node):
    """Joint states of k in, the same positions out as the command of k."""

    def __init__(self):
        super().__init__('relay_controller')
        self.latest = {}
        self.create_subscription(
            ContactArray,
            topics.CONTACTS,
            lambda m: self.latest.__setitem__('contacts', m),
            topics.INPUT_QOS,
        )
        self.create_subscription(
            PoseStamped,
            topics.OBJECT_POSE,
            lambda m: self.latest.__setitem__('pose', m),
            topics.INPUT_QOS,
        )
        self.create_subscription(
            JointState, topics.JOINT_STATES, self._on_joint_states, topics.INPUT_QOS
        )
        self.publisher = self.create_publisher(
            JointState, topics.JOINT_COMMANDS, topics.COMMAND_QOS
        )

    def _on_joint_states(self, msg: JointState) -> None:
        command = JointState(name=msg.name, position=msg.position)
        command.header.stamp = msg.header.stamp
        command.header.frame_id = topics.WORLD_FRAME
        self.publisher.publish(command)


if __name__ == '__main__':
    run(RelayController, 'relay_controller', executor='fast')
