"""The simulator node alone, in lockstep, driven by this test as the controller would."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from cosam_core.grasp_map import contact_frame
from cosam_msgs.msg import ContactArray
from cosam_msgs.srv import ResetGrasp
from cosam_ros import topics
from cosam_ros.conversions import array3, nanoseconds, time_from_sample
from cosam_ros.parameters import ParameterError
from cosam_sim import diagnostics
from graphutil import CONFIG_DIRS, log_text, node_command, running_nodes, simulator_in_process
import models
from msgfill import messages_equal

pytestmark = pytest.mark.ros

CONTROL_PERIOD_NS = 2_000_000
# Every lockstep status the simulator publishes (latched: a late subscriber gets the latest).
DIAGNOSTICS_QOS = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def simulator(**overrides) -> tuple:
    params = CONFIG_DIRS['cosam_sim'] / 'simulator.yaml'
    return ('simulator', node_command('cosam_sim', 'simulator_node', params, overrides))


class LockstepDriver:
    """Answers every sample k of the simulator with a joint command stamped k."""

    def __init__(
        self,
        ctx,
        targets: list,
        joint_names: list,
        samples: int,
        others: bool = False,
        wobble: float = 0.0,
    ):
        """others: before each command, also send commands stamped k − 1 and k + 1 with other
        targets (a node re-sending an old sample's output, one ahead); wobble [rad]: the
        targets of sample k move by wobble · sin(k / 10), so that a lost command shows."""
        self.ctx = ctx
        self.samples = samples
        self.others = others
        self.targets = np.array(targets, dtype=float)
        self.wobble = wobble
        self.other = JointState(name=joint_names, position=[t + 0.2 for t in targets])
        self.joint_states = {}
        self.truth_poses = {}
        self.contacts = {}
        self.truth_contacts = {}
        self.diagnostics = []
        self.command = JointState(name=joint_names, position=list(targets))
        self.pub = ctx.node.create_publisher(JointState, topics.JOINT_COMMANDS, topics.COMMAND_QOS)
        node = ctx.node
        node.create_subscription(
            JointState, topics.JOINT_STATES, self._on_state, topics.SENSOR_QOS
        )
        node.create_subscription(
            PoseStamped,
            topics.GROUND_TRUTH_OBJECT_POSE,
            lambda m: self._store(self.truth_poses, m),
            topics.SENSOR_QOS,
        )
        node.create_subscription(
            ContactArray,
            topics.CONTACTS,
            lambda m: self._store(self.contacts, m),
            topics.SENSOR_QOS,
        )
        node.create_subscription(
            ContactArray,
            topics.GROUND_TRUTH_CONTACTS,
            lambda m: self._store(self.truth_contacts, m),
            topics.SENSOR_QOS,
        )
        node.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append, DIAGNOSTICS_QOS
        )

    @staticmethod
    def _store(table, msg):
        table.setdefault(nanoseconds(msg.header.stamp) // CONTROL_PERIOD_NS, msg)

    def _on_state(self, msg):
        k = nanoseconds(msg.header.stamp) // CONTROL_PERIOD_NS
        if k in self.joint_states or k > self.samples:
            return
        self.joint_states[k] = msg
        if k < self.samples:
            if self.others:
                for other in (k - 1, k + 1) if k else (k + 1,):
                    self.other.header.stamp = time_from_sample(other, CONTROL_PERIOD_NS)
                    self.pub.publish(self.other)
            self.command.header.stamp = msg.header.stamp
            if self.wobble:
                self.command.position = (self.targets + self.wobble * np.sin(k / 10)).tolist()
            self.pub.publish(self.command)

    def run(self, timeout: float = 300.0) -> bool:
        tables = (self.joint_states, self.truth_poses, self.contacts, self.truth_contacts)
        return self.ctx.spin_until(
            lambda: all(self.samples in t for t in tables) and self.diagnostics, timeout
        )


RESET_TRIES = 5
RESET_WAIT = 10.0  # [s] wall per try: a hang guard


def reset_grasp(ctx, request=None) -> ResetGrasp.Response:
    """Call ResetGrasp (idempotent; default: the configured grasp), again if no response
    came: right after discovery a response can be lost while the client's response reader is
    still being matched."""
    client = ctx.node.create_client(ResetGrasp, topics.RESET_GRASP)
    assert ctx.spin_until(client.service_is_ready)
    request = request if request is not None else ResetGrasp.Request(use_default_position=True)
    for _ in range(RESET_TRIES):
        future = client.call_async(request)
        if ctx.spin_until(future.done, RESET_WAIT):
            return future.result()
        client.remove_pending_request(future)
    raise AssertionError(f'no ResetGrasp response in {RESET_TRIES} tries')


def run_hold(
    tmp_path, seconds: float, requests=(), others: bool = False, wobble: float = 0.0, **overrides
) -> LockstepDriver:
    """Hold the grasp `seconds` in lockstep after the ResetGrasp `requests` (each answered
    in turn; the last must succeed: default, the configured grasp); `driver.responses`;
    others, wobble: the driver's (LockstepDriver)."""
    samples = int(round(seconds / 0.002))
    # No lockstep timeout: the simulator waits at sample 0 for the driver, however long the
    # reset and discovery take (it advanced on its own after 5 s under CI load).
    overrides = {'lockstep_timeout': 0.0, **overrides}
    with running_nodes(tmp_path, [simulator(**overrides)]) as (ctx, procs):
        responses = [reset_grasp(ctx, request) for request in requests or (None,)]
        response = responses[-1]
        assert response.success, response.message
        names = [
            f'finger{i}_{j}'
            for i in (1, 2, 3)
            for j in ('abduction', 'proximal', 'distal', 'spin')
        ]
        driver = LockstepDriver(ctx, response.joint_positions, names, samples, others, wobble)
        driver.responses = responses
        finished = driver.run()
        assert procs['simulator'].poll() is None, log_text(tmp_path, 'simulator')
        assert finished, f'lockstep stalled at {len(driver.joint_states)} samples'
    return driver


def test_lockstep_hold_five_seconds(tmp_path):
    driver = run_hold(tmp_path, 5.0)
    ks = sorted(driver.truth_poses)
    p0 = np.array([getattr(driver.truth_poses[ks[0]].pose.position, a) for a in 'xyz'])
    p1 = np.array([getattr(driver.truth_poses[ks[-1]].pose.position, a) for a in 'xyz'])
    assert ks[-1] == driver.samples
    assert np.linalg.norm(p1 - p0) < 1e-3, 'ball drifted more than 1 mm'
    # Every sample of the run was answered exactly once, in order.
    assert sorted(driver.joint_states) == list(range(driver.samples + 1))
    last = driver.contacts[driver.samples]
    assert [c.finger for c in last.contacts] == [1, 2, 3]
    assert all(c.in_contact for c in last.contacts)
    assert last.header.frame_id == 'world'
    # The published tactile forces hold the ball up: their sum is its weight (m g, +z).
    total = np.zeros(3)
    for c in last.contacts:
        _, R_world_contact = contact_frame(array3(c.point_world), array3(c.normal_world))
        total += R_world_contact @ array3(c.force_contact)
    np.testing.assert_allclose(total, [0.0, 0.0, 0.08 * 9.81], atol=1e-3)
    # Without noise the tactile topic is the ground truth, field for field.
    assert messages_equal(last, driver.truth_contacts[driver.samples])
    # The lockstep was exact: the simulator said OK, 0 at start and never warned.
    assert [lockstep_timeouts(m) for m in driver.diagnostics] == [(DiagnosticStatus.OK, 0)]


def test_lockstep_is_repeatable_bit_for_bit(tmp_path):
    first = run_hold(tmp_path / 'a', 0.5)
    second = run_hold(tmp_path / 'b', 0.5)
    for k in (0, 100, first.samples):
        a, b = first.joint_states[k], second.joint_states[k]
        assert list(a.position) == list(b.position)
        assert list(a.velocity) == list(b.velocity)
        assert list(a.effort) == list(b.effort)


def test_lockstep_takes_the_command_of_the_sample_it_waits_for_alone(tmp_path):
    """Commands stamped with the sample before (a node's re-sent output) and after the one
    the simulator waits for, with other targets, change nothing: the same joint states bit for
    bit as a run without them (the simulator's own command-loss draw included)."""
    first = run_hold(tmp_path / 'a', 0.2, wobble=0.002, command_loss=0.1)
    second = run_hold(tmp_path / 'b', 0.2, others=True, wobble=0.002, command_loss=0.1)
    for k in range(first.samples + 1):
        a, b = first.joint_states[k], second.joint_states[k]
        assert list(a.position) == list(b.position), k


def test_bad_parameter_is_refused_at_start(tmp_path):
    import subprocess

    from rosutil import isolated_env, next_domain_id

    command = simulator(tactile_force_noise=-1.0)[1]
    result = subprocess.run(
        command, env=isolated_env(next_domain_id()), capture_output=True, text=True, timeout=120
    )
    assert result.returncode != 0
    assert 'tactile_force_noise' in result.stdout + result.stderr


def shape_model_file(tmp_path, name: str) -> str:
    """A model file of models.SHAPE_GRASPS[name]'s object (the shared model otherwise)."""
    from cosam_core.model import dump_model

    values = models.SHAPE_GRASPS[name][0]
    return str(dump_model(models.MODEL.with_overrides({'object': values}), tmp_path / 'm.yaml'))


def grasp_parameters(name: str) -> dict:
    """The simulator's initial grasp parameters of models.SHAPE_GRASPS[name]."""
    _, eta, patches = models.SHAPE_GRASPS[name]
    # An integer array override is written out (parameter_args writes lists as floats).
    patch_list = '[' + ','.join(str(p) for p in patches) + ']'
    return {
        'initial_contact_coordinates': eta.ravel().tolist(),
        'initial_object_patches': patch_list,
    }


def test_an_egg_starts_in_its_own_chart(tmp_path):
    """Started with an egg and a grasp in its chart, the simulator places it, holds it in
    lockstep and reports tactile η in the egg's chart where it was placed."""
    values, eta, _ = models.SHAPE_GRASPS['egg']
    egg = models.MODEL.with_overrides({'object': values}).object.surface().patches[0]
    driver = run_hold(
        tmp_path, 0.2, model_file=shape_model_file(tmp_path, 'egg'), **grasp_parameters('egg')
    )
    last = driver.contacts[driver.samples]
    assert all(c.in_contact for c in last.contacts)
    for i, c in enumerate(last.contacts):
        read = egg.point(np.array(c.contact_coordinates[0:2]))
        assert np.linalg.norm(read - egg.point(eta[i, 0:2])) < models.SHAPE_GRASP_CHART_TOLERANCE


def test_a_reset_grasp_names_its_patches_and_the_contacts_report_theirs(tmp_path):
    """The rounded box (faces −x, −y and the edge +x+y: patches 1, 3, 14): a ResetGrasp with
    the grasp's η and patches 1, 3, 5 (finger 3 on a face) is refused naming that face (the
    request's patches are used), the same η on 1, 3, 14 is placed, and the tactile contacts
    report each α_o's patch."""
    values, eta, patches = models.SHAPE_GRASPS['rounded_box']
    face = models.MODEL.with_overrides({'object': values}).object.surface().patches[5].name
    grasp = {'contact_coordinates': np.ravel(eta).tolist(), 'use_default_position': True}
    requests = (
        ResetGrasp.Request(object_patches=[1, 3, 5], **grasp),
        ResetGrasp.Request(object_patches=list(patches), **grasp),
    )
    driver = run_hold(
        tmp_path,
        0.1,
        requests,
        model_file=shape_model_file(tmp_path, 'rounded_box'),
        **grasp_parameters('rounded_box'),
    )
    refused = driver.responses[0]
    assert not refused.success and 'contact 3: α_o' in refused.message, refused.message
    assert f'off the {face}' in refused.message, refused.message
    last = driver.contacts[driver.samples]
    assert [(c.in_contact, c.object_patch) for c in last.contacts] == [
        (True, patch) for patch in patches
    ]


def _off_face_minus_x() -> list:
    """The rounded box's grasp with Finger One's α_o 40 mm along face −x: past its flat
    part."""
    eta = models.SHAPE_GRASPS['rounded_box'][1].copy()
    eta[0, 1] = 0.04
    return eta.ravel().tolist()


BAD_GRASPS = {
    'off the surface': (
        'rounded_box',
        {'initial_contact_coordinates': _off_face_minus_x()},
        'contact 1: α_o [0.0, 0.04] is off the face -x',
    ),
    'unknown patch': ('capsule', {'initial_object_patches': '[0,5,0]'}, 'patch 5 is unknown'),
    'unreachable': ('egg', {'initial_object_position': [0.0, 0.0, 0.4]}, 'cannot reach'),
}


@pytest.mark.parametrize('case', sorted(BAD_GRASPS))
def test_a_bad_initial_grasp_of_a_shape_is_one_line_at_start(tmp_path, case):
    """An initial grasp off the object's surface, on a patch it does not have or out of reach:
    the simulator says so in one line naming the parameters and does not run."""
    import subprocess

    from rosutil import isolated_env, next_domain_id

    name, change, reason = BAD_GRASPS[case]
    parameters = {**grasp_parameters(name), **change}
    command = simulator(model_file=shape_model_file(tmp_path, name), **parameters)[1]
    result = subprocess.run(
        command, env=isolated_env(next_domain_id()), capture_output=True, text=True, timeout=120
    )
    lines = (result.stdout + result.stderr).strip().splitlines()
    assert result.returncode != 0, lines
    assert 'cannot start: initial grasp of the' in lines[-1], lines
    assert 'initial_contact_coordinates, initial_object_patches' in lines[-1], lines
    assert reason in lines[-1], lines


LOCKSTEP_TIMEOUT = 0.2  # [s] wall: the simulator advances alone this soon without a command


def lockstep_timeouts(msg: DiagnosticArray) -> tuple:
    """(level, lockstep_timeouts) of the simulator's lockstep status in `msg`."""
    (status,) = [s for s in msg.status if s.name == diagnostics.LOCKSTEP]
    return status.level, diagnostics.lockstep_timeouts_of(status)


def test_a_sample_advanced_without_a_command_is_a_lockstep_warning(tmp_path):
    """Nobody commands the lockstep simulator: after lockstep_timeout it advances alone, and
    says so on /diagnostics each time (WARN, the count so far)."""
    with running_nodes(tmp_path, [simulator(lockstep_timeout=LOCKSTEP_TIMEOUT)]) as (ctx, procs):
        heard = []
        ctx.node.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, heard.append, DIAGNOSTICS_QOS
        )
        assert ctx.spin_until(lambda: any(lockstep_timeouts(m)[1] >= 2 for m in heard)), log_text(
            tmp_path, 'simulator'
        )
        assert procs['simulator'].poll() is None
    counts = [lockstep_timeouts(m) for m in heard]
    # Latched: a late subscriber gets the latest count first; each later one is one more.
    assert [c for _, c in counts] == list(range(counts[0][1], counts[-1][1] + 1))
    assert all(
        level == (DiagnosticStatus.WARN if c else DiagnosticStatus.OK) for level, c in counts
    )
    warning = next(m for m in heard if lockstep_timeouts(m)[1] >= 1).status[0]
    assert 'advanced without a command' in warning.message
    assert 'advancing, holding the last command' in log_text(tmp_path, 'simulator')


HELD_FOR = 5 * LOCKSTEP_TIMEOUT  # [s] wall: unheld, the simulator would be 5 samples in by then


def test_a_start_held_for_ground_truth_subscribers_publishes_sample_0_once_subscribed(tmp_path):
    """With lockstep_wait_for_ground_truth the simulator publishes no sample and does not time
    out while its ground truth has no subscriber; once both topics have one, the first pose and
    contacts they hear are sample 0's."""
    simulator_held = simulator(
        lockstep_timeout=LOCKSTEP_TIMEOUT, lockstep_wait_for_ground_truth=True
    )
    with running_nodes(tmp_path, [simulator_held]) as (ctx, procs):
        heard = {topics.DIAGNOSTICS: [], topics.JOINT_STATES: []}
        node = ctx.node
        node.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, heard[topics.DIAGNOSTICS].append, DIAGNOSTICS_QOS
        )
        node.create_subscription(
            JointState, topics.JOINT_STATES, heard[topics.JOINT_STATES].append, topics.SENSOR_QOS
        )
        assert ctx.spin_until(lambda: heard[topics.DIAGNOSTICS]), log_text(tmp_path, 'simulator')
        ctx.spin_until(lambda: False, HELD_FOR)
        assert heard[topics.JOINT_STATES] == [], 'published before its ground truth was heard'
        assert [lockstep_timeouts(m)[1] for m in heard[topics.DIAGNOSTICS]] == [0]
        for msg_type, topic in (
            (PoseStamped, topics.GROUND_TRUTH_OBJECT_POSE),
            (ContactArray, topics.GROUND_TRUTH_CONTACTS),
        ):
            heard[topic] = []
            node.create_subscription(msg_type, topic, heard[topic].append, topics.SENSOR_QOS)
        assert ctx.spin_until(lambda: all(heard.values())), log_text(tmp_path, 'simulator')
        assert procs['simulator'].poll() is None
    assert 'ground truth subscribed: starting at sample 0' in log_text(tmp_path, 'simulator')
    for topic in (topics.GROUND_TRUTH_OBJECT_POSE, topics.GROUND_TRUTH_CONTACTS):
        assert nanoseconds(heard[topic][0].header.stamp) == 0, topic


def test_a_start_held_for_ground_truth_that_is_not_published_is_refused():
    with pytest.raises(ParameterError, match='lockstep_wait_for_ground_truth needs'):
        with simulator_in_process(lockstep_wait_for_ground_truth=True, publish_ground_truth=False):
            pass
