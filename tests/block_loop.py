"""The controller's blocks in a closed loop with the simulated hand, in-process (no ROS).

`BlockLoop` runs what the composed controller process does for a sample, in dataflow order,
against `cosam_sim.simulation.HandSimulation`: the measured grasp from joint states, camera
pose and tactile contacts (warm-started from the last sample's contacts), the object motion
generator (eq. (12)), the contact motion generator (eq. (13)), the grasp force optimiser
(Problem 2, the planned wrench carried into the measured object frame as grasp_force_optimizer
does) and compliant motion control with the IK (eq. (9), (14), (15)); then two physics steps
(T0 = 2 ms). The path is a straight lift along the palm's z (the paper's §5 task: 100 mm in
10 s), or a hold where the object is. Used by benchmarks/bench_blocks.py and the closed-loop
tests (tests/controller/test_blocks_shapes.py).
"""

import time
from typing import Optional

import numpy as np
import pinocchio as pin

from cosam_controller.blocks import (
    CompliantMotionControl,
    ContactMotionGenerator,
    DesiredPath,
    GraspForceOptimizer,
    MeasuredGrasp,
    ObjectMotionGenerator,
)
from cosam_controller.servo import servo_gains
from cosam_core.grasp_model import object_weight_wrench
from cosam_core.model import load_model
from cosam_core.screws import screw_trajectory
from cosam_sim.simulation import HandSimulation, SimulationConfig
import models

T0 = 0.002  # control period [s]
LIFT = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # §5: a translation along the palm's z
LIFT_HEIGHT = 0.1  # [m]
LIFT_DURATION = 10.0  # [s]


def pose_of(sim: HandSimulation, noisy: bool = True) -> pin.SE3:
    """The camera frame of the object (world frame), as the vision topic carries it."""
    p, quat = sim.object_pose(noisy)
    return pin.SE3(pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).toRotationMatrix(), p)


class BlockLoop:
    """The simulated hand and the four blocks on a lift (the composed process's work).

    shape: None for the shared model's ball in the §5 grasp, or a key of
    `models.SHAPE_GRASPS` (the model with that object, its initial grasp in its own chart);
    height [m] and duration [s] of the lift; contacts_free: the contact motion generator
    climbs the grasp quality (§5), else the contacts are the initial ones; hold: a
    one-configuration path holding the object where it is (what the nodes do without one);
    start_sample: the lift starts at this sample, the object held where it is before.
    `in_contact` (3,) holds the tactile contact flags of the last sample measured.
    """

    def __init__(
        self,
        contacts_free: bool = True,
        duration: float = LIFT_DURATION,
        hold: bool = False,
        shape: Optional[str] = None,
        height: float = LIFT_HEIGHT,
        start_sample: int = 0,
    ):
        self.model = model = load_model()
        if shape is None:
            self.sim = HandSimulation(SimulationConfig())
            self.sim.reset_grasp()
        else:
            values, eta, patches = models.SHAPE_GRASPS[shape]
            self.model = model = model.with_overrides({'object': values})
            self.sim = HandSimulation(SimulationConfig(object=model.object))
            self.sim.reset_grasp(eta, object_patches=patches)
        self.hand = hand = self.sim.hand
        self.surface = model.object.surface()
        start = pose_of(self.sim)
        _, poses = screw_trajectory(start, LIFT, height, duration, T0)
        n = len(poses)
        tactile = self.sim.contacts()
        eta = np.array([c.contact_coordinates for c in tactile])
        patches = tuple(int(c.object_patch) for c in tactile)
        wrench = object_weight_wrench(start, model.object.mass, hand.gravity)
        self.path = DesiredPath(
            1,
            start_sample,
            list(poses),
            np.tile(eta, (n, 1, 1)),
            np.tile(self.sim.joint_positions(), (n, 1)),
            np.tile(wrench, (n, 1)),
            contacts_free=contacts_free,
            object_patches=patches,
        )
        if hold:
            self.path = DesiredPath.hold(
                start, eta, self.sim.joint_positions(), wrench, object_patches=patches
            )
        self.omg = ObjectMotionGenerator(T0)
        self.cmg = ContactMotionGenerator(T0, model.object)
        self.gfo = GraspForceOptimizer(hand, model)
        self.cmc = CompliantMotionControl(hand, servo_gains(hand), T0)
        self.k = 0
        self.last_grasp = None
        self.in_contact = None

    def measure(self) -> tuple:
        q, _, _ = self.sim.joint_state()
        contacts = self.sim.contacts()
        forces = np.array([c.force_contact for c in contacts])
        self.in_contact = np.array([c.in_contact for c in contacts])
        return q, pose_of(self.sim), forces, self.in_contact

    def blocks(self, k: int, q, T_world_object, forces, in_contact, clock=time.perf_counter):
        """The blocks of sample k; returns (joint targets, the five block times [s])."""
        path = self.path
        previous = None if self.last_grasp is None else self.last_grasp.contacts
        t0 = clock()
        grasp = MeasuredGrasp.from_measurements(
            self.hand, q, T_world_object, self.surface, forces, in_contact, previous=previous
        )
        t1 = clock()
        twist = self.omg.step(k, grasp.T_world_object, path)
        t2 = clock()
        rates = self.cmg.step(k, grasp.contacts, path, grasp.q, self.hand)
        t3 = clock()
        i = path.index(k + 1)  # F^d(k+1) carried into the measured object frame
        R = grasp.T_world_object.rotation.T @ path.poses[i].rotation
        planned = path.wrenches[i]
        wrench = np.concatenate([R @ planned[:3], R @ planned[3:]])
        result, _ = self.gfo.step(grasp, wrench)
        t4 = clock()
        target = self.cmc.step(grasp, twist, rates, result.x.reshape(3, 3), result.tau)
        t5 = clock()
        self.last_grasp = grasp
        return target, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)

    def step(self, profile=None, clock=time.thread_time) -> tuple:
        measurement = self.measure()
        if profile is not None:
            profile.enable()
        target, times = self.blocks(self.k, *measurement, clock=clock)
        if profile is not None:
            profile.disable()
        self.sim.set_joint_targets(target)
        self.sim.step(int(round(T0 / self.sim.config.timestep)))
        self.k += 1
        return target, times
