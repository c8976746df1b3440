"""Compliant motion control and inverse kinematics node: eq. (9), (14), (15), then IK.

Combines, for sample k, the object twist (eq. (12)), the contact velocities (eq. (13)) and the
optimised grasp forces (Problem 2) with the measured state, and publishes the joint position
targets of the servos. It also watches the grasp: a contact at its friction limit, a lost
contact or an infeasible force problem for too long puts the graph in a safe hold (the object
stops, the squeeze stays) and the status topic says why.
"""

import math

from geometry_msgs.msg import TwistStamped
import numpy as np
import pinocchio as pin
from sensor_msgs.msg import JointState

from cosam_controller.blocks import CompliantMotionControl
from cosam_controller.messages import contact_rates_of, grasp_forces_of, twist_of
from cosam_controller.node_base import ControllerNode, run_node
from cosam_controller.safety import GraspMonitor
from cosam_controller.servo import servo_gains
from cosam_core.contact_motion import contact_quality
from cosam_msgs.msg import ContactVelocities, GraspForces, ManipulationStatus
from cosam_ros import topics
from cosam_ros.cdr_writers import JointStateWriter, sample_stamp
from cosam_ros.parameters import ParameterSpec

PARAMETERS = [
    ParameterSpec('compliance_normal', 0.02, 'K_c along the contact normal [m/(N·s)]', 0.0, 1.0),
    ParameterSpec(
        'compliance_tangential', 0.0, 'K_c along the contact tangents [m/(N·s)]', 0.0, 1.0
    ),
    ParameterSpec(
        'max_compliance_speed', 0.02, 'largest tip speed of the compliance term [m/s]', 0.0, 1.0
    ),
    ParameterSpec(
        'damping', 1e-4, 'damping of the least-squares inverse kinematics [m]', 0.0, 1.0
    ),
    ParameterSpec('baseline', False, 'eq. (10) alone: θ̇ = J⁺ Gᵀ V_po (Example 1)'),
    ParameterSpec(
        'fault_samples', 25, 'samples a fault must last before the safe hold', 1, 100000
    ),
    ParameterSpec(
        'success_position_tolerance',
        0.001,
        'path done and within this of the goal: succeeded [m]',
        1e-6,
        0.1,
    ),
    ParameterSpec('success_orientation_tolerance', 0.0175, 'and within this [rad]', 1e-6, 1.0),
]


class CompliantMotionControlNode(ControllerNode):
    """Publishes the joint position targets of every sample on /hand/joint_commands."""

    UPSTREAM = {
        'twist': (TwistStamped, topics.OBJECT_TWIST),
        'contact_velocities': (ContactVelocities, topics.CONTACT_VELOCITIES),
        'grasp_forces': (GraspForces, topics.GRASP_FORCES),
    }

    def __init__(self, bus=None):
        super().__init__('compliant_motion_control', PARAMETERS, bus)
        p = self.params
        self.block = CompliantMotionControl(
            self.hand,
            servo_gains(self.hand),
            p['control_period'],
            compliance_normal=p['compliance_normal'],
            compliance_tangential=p['compliance_tangential'],
            max_compliance_speed=p['max_compliance_speed'],
            damping=p['damping'],
            baseline=p['baseline'],
            spin_locked=p['lock_spin_joints'],
        )
        self.monitor = GraspMonitor(
            self.model.object.friction, self.model.grasp.friction_use_limit, p['fault_samples']
        )
        self.command_publisher = self.output_publisher(
            JointState, topics.JOINT_COMMANDS, topics.COMMAND_QOS
        )
        # The command written as CDR bytes (cosam_ros.cdr), not built as a message.
        self.command_writer = JointStateWriter(
            self.joint_names, topics.WORLD_FRAME, positions_only=True
        )
        self.status_publisher = self.output_publisher(
            ManipulationStatus, topics.STATUS, topics.SENSOR_QOS
        )
        self.result_state = None

    def on_new_path(self, path):
        self.monitor.reset()
        self.result_state = None

    def compute(self, k, inputs, grasp, path):
        forces = grasp_forces_of(inputs['grasp_forces'])
        twist = twist_of(inputs['twist'])
        rates = contact_rates_of(inputs['contact_velocities'])
        fault = self.monitor.update(grasp, forces.feasible and not forces.held)
        # Safe hold on a lasting fault: the object and the contacts stop, the squeeze stays.
        target = self.block.step(
            grasp, twist, rates, forces.forces, forces.efforts, hold=fault is not None
        )
        command = self.command_writer.serialize(*sample_stamp(k, self.period_ns), target)
        self.publish_sample_output(self.command_publisher, k, lambda: command)
        if self.bus is not None:
            # The observers' copies of the sample's outputs now, before the status: an observer
            # that has the status of k has everything else of k on its way.
            self.bus.flush()
        self.publish_status(k, grasp, path, forces, fault)

    def publish_status(self, k, grasp, path, forces, fault):
        p = self.params
        T_desired = path.poses[path.index(k)]
        position = grasp.T_world_object.translation
        rotation = grasp.T_world_object.rotation
        position_error = _length(T_desired.translation - position)
        orientation_error = _length(pin.log3(T_desired.rotation.T @ rotation))
        goal = path.poses[-1]
        goal_position_error = _length(goal.translation - position)
        goal_orientation_error = _length(pin.log3(goal.rotation.T @ rotation))
        status = ManipulationStatus(
            path_id=path.path_id, sample=k, progress=float(path.progress(k))
        )
        status.header.stamp = self.stamp(k)
        status.header.frame_id = topics.WORLD_FRAME
        status.position_error = position_error
        status.orientation_error = orientation_error
        status.grasp_quality = contact_quality(
            self.object_surface,
            grasp.contacts.object_patches,
            grasp.eta[:, 0:2],
            self.model.object.bounding_radius,
        )
        status.friction_margin = forces.friction_margin
        if fault is not None:
            status.state = (
                ManipulationStatus.ABORTED if path.path_id else ManipulationStatus.SAFE_HOLD
            )
            status.reason = f'safe hold: {fault}'
        elif path.path_id == 0:
            status.state = ManipulationStatus.IDLE
            status.reason = 'holding the object, no path'
        elif not path.finished(k):
            status.state = ManipulationStatus.EXECUTING
            status.reason = 'following the path'
            if path.contacts_free and p['lock_spin_joints']:
                status.reason += (
                    '; contact motion refused: spin joints locked, the contacts cannot roll'
                )
        elif (
            goal_position_error <= p['success_position_tolerance']
            and goal_orientation_error <= p['success_orientation_tolerance']
        ):
            status.state = ManipulationStatus.SUCCEEDED
            status.reason = (
                f'goal reached: {1000 * goal_position_error:.2f} mm, '
                f'{np.rad2deg(goal_orientation_error):.2f} deg'
            )
            if path.contacts_free and p['lock_spin_joints']:
                status.reason += '; contacts not moved: spin joints locked'
        else:
            status.state = ManipulationStatus.EXECUTING
            status.reason = (
                f'path done, settling: {1000 * goal_position_error:.2f} mm from the goal'
            )
        self.publish_sample_output(self.status_publisher, k, lambda: status)


def _length(vector: np.ndarray) -> float:
    """‖v‖ of a 3-vector (np.linalg.norm's wrapper costs more than the norm)."""
    return math.sqrt(vector @ vector)


def main():
    run_node(CompliantMotionControlNode)


if __name__ == '__main__':
    main()
