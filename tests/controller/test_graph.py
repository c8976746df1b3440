"""The simulator and the four controller nodes in lockstep: hold, track a screw, drop inputs."""

from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest

from cosam_core.contact_models import cone_margin
from cosam_core.screws import screw_trajectory
from cosam_msgs.msg import (
    ContactArray,
    GraspConfiguration,
    GraspForces,
    GraspPath,
    ManipulationStatus,
)
from cosam_ros import topics
from cosam_ros.conversions import (
    array3,
    nanoseconds,
    pose_from_se3,
    se3_from_pose,
    time_from_sample,
)
from graphutil import controller_nodes, log_text, running_nodes, simulator_node

pytestmark = [pytest.mark.ros, pytest.mark.graph]

T0_NS = 2_000_000
JOINTS = [f'finger{i}_{j}' for i in (1, 2, 3) for j in ('abduction', 'proximal', 'distal',
                                                          'spin')]


class GraphObserver:
    """Records what the graph publishes, keyed by sample k."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.truth = {}
        self.contacts = {}
        self.forces = {}
        self.status = {}
        node = ctx.node
        node.create_subscription(PoseStamped, topics.GROUND_TRUTH_OBJECT_POSE,
                                 lambda m: self._store(self.truth, m), topics.SENSOR_QOS)
        node.create_subscription(ContactArray, topics.GROUND_TRUTH_CONTACTS,
                                 lambda m: self._store(self.contacts, m), topics.SENSOR_QOS)
        node.create_subscription(GraspForces, topics.GRASP_FORCES,
                                 lambda m: self._store(self.forces, m), topics.COMMAND_QOS)
        node.create_subscription(ManipulationStatus, topics.STATUS,
                                 lambda m: self._store(self.status, m), topics.SENSOR_QOS)
        self.path_pub = node.create_publisher(GraspPath, topics.PATH, topics.LATCHED_QOS)

    @staticmethod
    def _store(table, msg):
        table.setdefault(nanoseconds(msg.header.stamp) // T0_NS, msg)

    def latest_sample(self) -> int:
        return max(self.status) if self.status else -1

    def wait_for_sample(self, k: int, timeout: float = 600.0) -> bool:
        return self.ctx.spin_until(lambda: self.latest_sample() >= k, timeout)

    def position(self, k: int) -> np.ndarray:
        return array3(self.truth[k].pose.position)


def screw_path(observer, k_start, displacement, duration, hold) -> GraspPath:
    """A path moving the object by `displacement` [m] along a screw, contacts as measured."""
    k_now = max(k for k in observer.truth if k in observer.contacts)
    start = se3_from_pose(observer.truth[k_now].pose)
    eta = [v for c in observer.contacts[k_now].contacts for v in c.contact_coordinates]
    distance = float(np.linalg.norm(displacement))
    twist = np.concatenate([np.asarray(displacement) / distance, np.zeros(3)])
    _, poses = screw_trajectory(start, twist, distance, duration, T0_NS * 1e-9)
    poses = list(poses) + [poses[-1]] * int(round(hold / (T0_NS * 1e-9)))
    msg = GraspPath(path_id=1, sample_period=T0_NS * 1e-9, contacts_free=False,
                    joint_names=JOINTS)
    msg.header.frame_id = topics.WORLD_FRAME
    msg.start_time = time_from_sample(k_start, T0_NS)
    weight = 0.08 * 9.81
    for pose in poses:
        c = GraspConfiguration(object_pose=pose_from_se3(pose), contact_coordinates=eta,
                               joint_positions=[0.0] * 12)
        c.object_wrench.force.z = weight   # upright ball: object frame = world orientation
        msg.configurations.append(c)
    return msg


def check_forces_in_cones(observer, mu=0.9):
    """Every desired contact force of the run is inside the exact friction cone (3)."""
    worst = min(cone_margin(np.asarray(m.contact_forces[3 * i:3 * i + 3]), mu)
                for m in observer.forces.values() for i in range(3))
    assert worst >= -1e-9, f'a desired force left its cone by {-worst} N'
    assert all(m.feasible for m in observer.forces.values())


@pytest.fixture
def graph(tmp_path):
    nodes = [simulator_node(lockstep_timeout=2.0)] + controller_nodes()
    with running_nodes(tmp_path, nodes) as (ctx, procs):
        observer = GraphObserver(ctx)
        assert observer.wait_for_sample(10, timeout=120.0), {
            n: log_text(tmp_path, n)[-2000:] for n in procs}
        yield observer, procs, tmp_path
        for name, proc in procs.items():
            assert proc.poll() is None, f'{name} died:\n{log_text(tmp_path, name)[-3000:]}'


def test_graph_holds_and_tracks_a_screw_along_z(graph):
    observer, procs, tmp_path = graph
    k0 = observer.latest_sample() + 25
    observer.path_pub.publish(screw_path(observer, k0, [0.0, 0.0, 0.01], 2.0, 3.0))
    k_end = k0 + 2500
    assert observer.wait_for_sample(k_end), log_text(tmp_path, 'compliant_motion_control')
    start = observer.position(k0)
    end = observer.position(k_end)
    np.testing.assert_allclose(end - start, [0.0, 0.0, 0.01], atol=1e-3)
    assert observer.status[k_end].state == ManipulationStatus.SUCCEEDED
    assert observer.status[k_end].path_id == 1
    # Never dropped: the ball stayed between the fingertips throughout.
    heights = [observer.position(k)[2] for k in range(k0, k_end + 1) if k in observer.truth]
    assert min(heights) > start[2] - 1e-3
    check_forces_in_cones(observer)
    # The measured normal forces follow the desired ones at the end.
    desired = np.asarray(observer.forces[k_end].contact_forces).reshape(3, 3)[:, 2]
    measured = np.array([c.force_contact.z for c in observer.contacts[k_end].contacts])
    np.testing.assert_allclose(measured, desired, atol=0.1)
