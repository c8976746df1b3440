"""The four controller nodes composed in one process, talking intra-process.

The same four nodes as `object_motion_generator`, `contact_motion_generator`,
`grasp_force_optimizer` and `compliant_motion_control` (names, parameters, topics, services),
in one process on one single-threaded executor, like an rclcpp component container with
intra-process communication (cosam_ros.intra_process):

- the sensor inputs and the path are deserialised once for the four nodes, and the measured
  grasp of a sample is computed once;
- the blocks' outputs (object twist, contact velocities, grasp forces) reach compliant motion
  control as Python objects, within the callback of the sample's last input; they are also
  published on DDS while anything outside the process subscribes (a recorder, `cosam echo`).

So a sample costs two DDS hops (simulator → controller → simulator) instead of four processes
in series. Run it instead of the four node executables (`scripts/run --composed`), with the
same parameter file: `python -m cosam_controller.composed --ros-args --params-file
config/controller.yaml [-p compliant_motion_control:damping:=0.001 ...]`. A node of this
process cannot be renamed with `-r __node:=`; that would rename all four.
"""

from cosam_controller.compliant_motion_control import CompliantMotionControlNode
from cosam_controller.contact_motion_generator import ContactMotionGeneratorNode
from cosam_controller.grasp_force_optimizer import GraspForceOptimizerNode
from cosam_controller.object_motion_generator import ObjectMotionGeneratorNode
from cosam_ros import topics
from cosam_ros.intra_process import IntraProcessBus
from cosam_ros.main import run

# In dataflow order: the three blocks, then the node that combines their outputs.
NODE_CLASSES = (
    ObjectMotionGeneratorNode,
    ContactMotionGeneratorNode,
    GraspForceOptimizerNode,
    CompliantMotionControlNode,
)
INTRA_PROCESS_TOPICS = (topics.OBJECT_TWIST, topics.CONTACT_VELOCITIES, topics.GRASP_FORCES)


def composed_nodes() -> list:
    """The four controller nodes on one intra-process bus (after rclpy.init)."""
    bus = IntraProcessBus(INTRA_PROCESS_TOPICS)
    nodes = []
    try:
        for node_class in NODE_CLASSES:
            nodes.append(node_class(bus=bus))
        bus.check()
    except BaseException:
        for node in reversed(nodes):
            node.destroy_node()
        raise
    return nodes


def main():
    run(composed_nodes, 'controller', executor='fast')


if __name__ == '__main__':
    main()
