"""Contact motion generator node: η̇^d(k) by eq. (13) (see blocks.ContactMotionGenerator)."""

import numpy as np

from cosam_controller.blocks import ContactMotionGenerator
from cosam_controller.messages import ContactRatesOutput, contact_velocities_message
from cosam_controller.node_base import ControllerNode, run_node
from cosam_msgs.msg import ContactVelocities
from cosam_ros import topics
from cosam_ros.parameters import ParameterSpec

PARAMETERS = [
    ParameterSpec(
        'time_constant', 0.5, 'T_c of the contact correction of eq. (13) [s]', 1e-4, 10.0
    ),
    ParameterSpec(
        'max_contact_rate',
        0.06,
        'largest rate of a contact on the object [rad/s] (other shapes than the ball: '
        'a surface speed of this times the object bounding radius)',
        0.0,
        2.0,
    ),
    ParameterSpec(
        'quality_gain',
        2.0,
        'gain of the ascent of the grasp quality (the ball: contact triangle area, other '
        'shapes: squeeze balance) [per second, times the gradient in chart units]',
        0.0,
        100.0,
    ),
    ParameterSpec(
        'latitude_limit',
        0.35,
        'contacts stay within this latitude band [rad] (the ball)',
        0.0,
        1.5,
    ),
    ParameterSpec(
        'joint_limit_margin',
        0.05,
        'a finger this close to a joint limit stops moving its contact [rad]',
        0.0,
        1.0,
    ),
    ParameterSpec(
        'control_latitude',
        False,
        'also control contact latitudes (hands with a spare joint for it)',
    ),
    ParameterSpec('baseline', False, 'contact motion off: eq. (10) alone (Example 1)'),
]


class ContactMotionGeneratorNode(ControllerNode):
    """Publishes the desired contact velocities of every sample on /cosam/contact_velocities."""

    def __init__(self, bus=None):
        super().__init__('contact_motion_generator', PARAMETERS, bus)
        p = self.params
        # With locked spin joints a contact cannot roll along the ball: hold the contacts.
        self.contacts_fixed = p['baseline'] or p['lock_spin_joints']
        if p['lock_spin_joints'] and not p['baseline']:
            self.get_logger().warn(
                'spin joints locked: contacts cannot roll, contact motion is off'
            )
        self.block = ContactMotionGenerator(
            p['control_period'],
            self.model.object,
            time_constant=p['time_constant'],
            max_contact_rate=p['max_contact_rate'],
            quality_gain=p['quality_gain'],
            latitude_limit=p['latitude_limit'],
            joint_limit_margin=p['joint_limit_margin'],
            control_latitude=p['control_latitude'],
            baseline=self.contacts_fixed,
        )
        self.publisher = self.output_publisher(
            ContactVelocities, topics.CONTACT_VELOCITIES, topics.COMMAND_QOS
        )

    def on_new_path(self, path):
        self.block.desired_alpha = None

    def compute(self, k, inputs, grasp, path):
        rates = np.asarray(self.block.step(k, grasp.contacts, path, grasp.q, self.hand))
        self.publish_output(
            self.publisher,
            ContactRatesOutput(k, rates),
            lambda: contact_velocities_message(
                rates, k, self.stamp(k), topics.OBJECT_FRAME, self.contacts_fixed
            ),
        )


def main():
    run_node(ContactMotionGeneratorNode)


if __name__ == '__main__':
    main()
