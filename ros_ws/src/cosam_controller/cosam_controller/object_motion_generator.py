"""Object motion generator node: V_po^d(k) by eq. (12) (see blocks.ObjectMotionGenerator) from
g_po^m(k), which it also publishes when it is the object state estimate (/object/pose_estimate,
the node being the one that uses it in eq. (12)); in separate processes it is the node that
runs the estimator, and the other controller nodes take the estimate from that topic."""

from geometry_msgs.msg import PoseWithCovarianceStamped, TwistStamped

from cosam_controller.blocks import ObjectMotionGenerator
from cosam_controller.messages import ObjectTwistOutput
from cosam_controller.node_base import ControllerNode, run_node
from cosam_ros import topics
from cosam_ros.cdr_writers import PoseWithCovarianceWriter, TwistStampedWriter, sample_stamp
from cosam_ros.events import publisher_events
from cosam_ros.parameters import ParameterSpec

PARAMETERS = [
    ParameterSpec(
        'time_constant',
        0.1,
        'T_c of the pose correction of eq. (12) [s]; T0 gives eq. (12) verbatim',
        1e-4,
        10.0,
    ),
    ParameterSpec('max_linear_speed', 0.05, 'largest object speed commanded [m/s]', 1e-4, 1.0),
    ParameterSpec(
        'max_angular_speed', 1.0, 'largest object rotation rate commanded [rad/s]', 1e-4, 10.0
    ),
]


class ObjectMotionGeneratorNode(ControllerNode):
    """Publishes the desired object twist of every sample on /cosam/object_twist."""

    RUNS_ESTIMATOR = True

    def __init__(self, bus=None):
        super().__init__('object_motion_generator', PARAMETERS, bus)
        p = self.params
        self.block = ObjectMotionGenerator(
            p['control_period'], p['time_constant'], p['max_linear_speed'], p['max_angular_speed']
        )
        self.publisher = self.output_publisher(
            TwistStamped, topics.OBJECT_TWIST, topics.COMMAND_QOS
        )
        # On DDS in both layouts: the other nodes' input in separate processes, else observers'.
        self.estimate_publisher = (
            self.create_publisher(
                PoseWithCovarianceStamped,
                topics.OBJECT_POSE_ESTIMATE,
                topics.SENSOR_QOS,
                event_callbacks=publisher_events(self, topics.OBJECT_POSE_ESTIMATE),
            )
            if self.estimating
            else None
        )
        # Both written as CDR bytes (cosam_ros.cdr), not built as messages.
        self.twist_writer = TwistStampedWriter(topics.OBJECT_FRAME)
        self.estimate_writer = PoseWithCovarianceWriter(topics.WORLD_FRAME)

    def _estimate_message(self, k: int, estimate):
        def message():
            return self.estimate_writer.serialize(
                estimate.T_world_object, estimate.covariance, *sample_stamp(k, self.period_ns)
            )

        return message

    def on_estimate(self, k, estimate):
        if self.bus is None:  # at once: the other nodes' samples wait for it
            self.publish_sample_output(
                self.estimate_publisher, k, self._estimate_message(k, estimate)
            )

    def compute(self, k, inputs, grasp, path):
        stamp = sample_stamp(k, self.period_ns)
        if self.bus is not None and grasp.estimate is not None:
            # The nodes of this process share the estimate: on DDS for observers only.
            self.publish_after_command(
                self.estimate_publisher, self._estimate_message(k, grasp.estimate)
            )
        twist = self.block.step(k, grasp.T_world_object, path)
        self.publish_output(
            self.publisher,
            ObjectTwistOutput(k, twist),
            lambda: self.twist_writer.serialize(twist, *stamp),
        )


def main():
    run_node(ObjectMotionGeneratorNode)


if __name__ == '__main__':
    main()
