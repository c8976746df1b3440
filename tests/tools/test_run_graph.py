"""The run script with the whole graph: the `interactive` scenario (all six nodes, the
ball held at the optimal grasp, and the scene node) in lockstep on an isolated domain,
recording; `cosam goal` sends a short goal, SIGINT stops the run; the MCAP reads back with
mcap_ros2 (Foxglove's ROS 2 parser) and rosbags (every message of every topic, both readers
agreeing, sensible values), the recorded 3D scene is where the simulator's hand and ball were,
and `cosam plot` draws it. Every node ran the run's model, and the lockstep was exact once the
graph was up."""

import dataclasses
import json
import math
import os
from pathlib import Path
import signal

from matplotlib import image
from mcap_ros2.reader import read_ros2_messages
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from runutil import run_script
from toolutil import log_text, run_cosam
from visualization_msgs.msg import Marker
import yaml

from cosam_cli import scenario
from cosam_description import HAND_MJCF
from cosam_viz import scene
from rosutil import wait_for

pytestmark = [pytest.mark.ros, pytest.mark.graph]

HANG_GUARD = 600.0  # [s] wall: hang guards only, never speed assertions
JOINTS = [f'finger{i}_{j}' for i in (1, 2, 3) for j in ('abduction', 'proximal', 'distal', 'spin')]
LIFT = 0.01  # [m] the goal: 10 mm up
# The topics of architecture.md that the six nodes publish (all recorded by --all).
GRAPH_TOPICS = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/hand/joint_states': 'sensor_msgs/msg/JointState',
    '/hand/contacts': 'cosam_msgs/msg/ContactArray',
    '/object/pose': 'geometry_msgs/msg/PoseStamped',
    '/sim/ground_truth/object_pose': 'geometry_msgs/msg/PoseStamped',
    '/sim/ground_truth/contacts': 'cosam_msgs/msg/ContactArray',
    '/hand/joint_commands': 'sensor_msgs/msg/JointState',
    '/cosam/object_twist': 'geometry_msgs/msg/TwistStamped',
    '/cosam/contact_velocities': 'cosam_msgs/msg/ContactVelocities',
    '/cosam/grasp_forces': 'cosam_msgs/msg/GraspForces',
    '/cosam/status': 'cosam_msgs/msg/ManipulationStatus',
    '/cosam/path': 'cosam_msgs/msg/GraspPath',
    '/cosam/model': 'std_msgs/msg/String',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/cosam/scene': 'visualization_msgs/msg/MarkerArray',
}
NODES = (
    'simulator',
    'planner',
    'object_motion_generator',
    'contact_motion_generator',
    'grasp_force_optimizer',
    'compliant_motion_control',
    'scene',
)
# Published at every control sample with the sample's stamp, and their frames (REP 103:
# the palm `world`; V_po^d, η̇^d and the grasp forces in the object frame `ball`).
PER_SAMPLE = {
    '/hand/joint_states': 'world',
    '/hand/contacts': 'world',
    '/object/pose': 'world',
    '/sim/ground_truth/object_pose': 'world',
    '/sim/ground_truth/contacts': 'world',
    '/hand/joint_commands': 'world',
    '/cosam/status': 'world',
    '/cosam/object_twist': 'ball',
    '/cosam/contact_velocities': 'ball',
    '/cosam/grasp_forces': 'ball',
}
FIGURES = (
    'fig4_top_view.png',
    'fig7_contact_trajectories.png',
    'fig8_grasp_forces.png',
    'contact_paths.png',
    'grasp_quality.png',
    'tracking_error.png',
    'object_estimate.png',
)
SUCCEEDED = 3  # cosam_msgs/ManipulationStatus.SUCCEEDED
TOLERANCE = 1e-4  # [m] 0.1 mm: the scene's markers against the simulator's geoms
SCENE_WINDOW = 10_000_000  # [ns] simulated: the inputs a scene array may have been made of
SCENE_INPUTS = ('/hand/joint_states', '/sim/ground_truth/object_pose', '/hand/contacts')
SCENE_CONFIG = scenario.NODES[scenario.VIEWER].config  # the parameter file the run script gives it


def stamp_ns(msg) -> int:
    """header.stamp (or a Clock's clock) of a decoded message [ns]."""
    t = msg.clock if hasattr(msg, 'clock') else msg.header.stamp
    return int(t.sec) * 10**9 + int(t.nanosec)


def as_plain(value) -> object:
    """A decoded message (mcap_ros2 or rosbags) as nested dicts, lists and floats."""
    if isinstance(value, (str, bool, int, float)):
        return value
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [as_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if dataclasses.is_dataclass(value):
        # rosbags: its dataclasses also hold the constants (ROS 2 spells them upper case,
        # fields lower case) and __msgtype__.
        names = [
            f.name
            for f in dataclasses.fields(value)
            if not f.name.startswith('__') and not f.name.isupper()
        ]
    else:  # mcap_ros2: the fields are the slots
        names = list(value.__slots__)
    return {n: as_plain(getattr(value, n)) for n in names}


def assert_finite(tree, where: str) -> None:
    """Every number in a plain message tree is finite."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            assert_finite(value, f'{where}.{key}')
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            assert_finite(value, f'{where}[{i}]')
    elif isinstance(tree, float):
        assert math.isfinite(tree), where


def position(pose) -> np.ndarray:
    return np.array([pose.position.x, pose.position.y, pose.position.z])


def test_run_graph_records_a_goal_from_cosam_goal_and_reads_back(tmp_path):
    with run_script(
        tmp_path,
        '--scenario',
        'interactive',
        '--clock',
        'lockstep',
        '--record',
        '--no-plot',
        '--duration',
        '60',
        '--ready-timeout',
        '300',
    ) as (proc, log, env, run_dir):
        assert wait_for(
            lambda: 'ready:' in log_text(log) or proc.poll() is not None, HANG_GUARD
        ), log_text(log)
        assert 'ready: 7 node(s) up' in log_text(log), log_text(log)
        goal = run_cosam(
            ['goal', '0', '0', str(LIFT), '--relative', '--duration', '2', '--wait', '60'],
            env,
            timeout=HANG_GUARD,
        )
        assert goal.returncode == 0, goal.stdout + goal.stderr + log_text(log)[-4000:]
        assert goal.stdout.startswith('result: SUCCEEDED (code 0): goal reached'), goal.stdout
        assert 'sending goal:' in goal.stderr and '100%' in goal.stderr
        assert proc.poll() is None, log_text(log)
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=HANG_GUARD) == 0, log_text(log)
    text = log_text(log)
    assert 'stopped: SIGINT received' in text and 'Traceback' not in text, text
    assert 'exception was never retrieved' not in text, text  # a clean stop of each node
    for name in ('simulator', 'planner', 'compliant_motion_control'):
        assert f'[{name}]' in text
    summary = json.loads((run_dir / 'summary.json').read_text())
    # While the nodes start, the simulator may advance alone (counted apart); from ready on,
    # every sample advanced on its command.
    assert summary['lockstep_timeouts'] is not None, summary
    assert summary['lockstep_timeouts'] == summary['lockstep_timeouts_before_ready'], summary
    assert sorted(summary['model']['nodes']) == sorted(f'/{n}' for n in NODES), summary
    decoded = check_recording(run_dir / 'recording.mcap')
    check_scene(decoded)
    check_plots(run_dir / 'recording.mcap', tmp_path / 'plots', env)


def test_a_run_stopped_while_its_goal_executes_ends_cleanly(tmp_path):
    # The §5 goal's path starts about 1 s in; the run stops at 3 s simulated, mid-path: every
    # node stops on SIGINT without a traceback (the planner's goal, whose feedback publisher
    # goes with the context, included) and the summary says the goal did not finish.
    with run_script(
        tmp_path, '--composed', '--no-record', '--no-plot', '--no-viz', '--duration', '3'
    ) as (proc, log, _, run_dir):
        assert wait_for(lambda: proc.poll() is not None, HANG_GUARD), log_text(log)[-4000:]
        assert proc.returncode == 0, log_text(log)[-4000:]
    text = log_text(log)
    assert 'stopped: 3 s simulated' in text and 'Traceback' not in text, text[-4000:]
    for noise in ('Goal state not set', 'never retrieved', 'RCLError'):
        assert noise not in text, text[-4000:]
    assert 'result: none (stopped before the goal finished)' in text, text[-4000:]
    assert '[planner]' in text and 'following path 1' in text, text[-4000:]
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['result'] is None, summary


def check_recording(mcap: Path) -> None:
    """Both readers decode every message of every topic alike, with sensible values."""
    # mcap_ros2: every message of every topic decodes.
    decoded, log_times, types = {}, {}, {}
    for m in read_ros2_messages(str(mcap)):
        decoded.setdefault(m.channel.topic, []).append(m.ros_msg)
        log_times.setdefault(m.channel.topic, []).append(m.log_time_ns)
        types[m.channel.topic] = m.schema.name
    for topic, msgtype in GRAPH_TOPICS.items():
        assert decoded.get(topic), f'{topic} not recorded (got {sorted(decoded)})'
        assert types[topic] == msgtype, topic
    for topic, times in log_times.items():
        assert np.all(np.diff(times) >= 0), f'{topic}: receive times go back'

    # rosbags: the same messages, field by field.
    with AnyReader([mcap]) as reader:
        rosbags = {}
        for connection, _, raw in reader.messages():
            rosbags.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype)
            )
        connections = {c.topic: c.msgtype for c in reader.connections}
    assert sorted(rosbags) == sorted(decoded)
    assert {t: connections[t] for t in types} == types
    for topic, messages in decoded.items():
        assert len(rosbags[topic]) == len(messages), topic
        step = max(1, len(messages) // 200)  # every message decodes; 200 compared per topic
        for i in range(0, len(messages), step):
            plain = as_plain(messages[i])
            assert as_plain(rosbags[topic][i]) == plain, f'{topic}[{i}]'
            assert_finite(plain, f'{topic}[{i}]')

    # Sensible values. Stamps: one message per control sample, increasing by T0 = 2 ms
    # (lockstep: the simulator may re-publish a sample while it waits; nothing goes back).
    for topic in (*PER_SAMPLE, '/clock'):
        stamps = np.array([stamp_ns(m) for m in decoded[topic]])
        assert np.all(np.diff(stamps) >= 0), f'{topic}: stamps go back'
        assert stamps[-1] - stamps[0] > 10**9, f'{topic}: under 1 s simulated'
        if topic in PER_SAMPLE:
            assert np.all(stamps % 2_000_000 == 0), topic
            assert all(m.header.frame_id == PER_SAMPLE[topic] for m in decoded[topic]), topic
    for topic in ('/hand/joint_states', '/hand/joint_commands'):
        assert all(list(m.name) == JOINTS for m in decoded[topic]), topic
    assert all(len(m.position) == 12 for m in decoded['/hand/joint_states'])
    for topic in ('/hand/contacts', '/sim/ground_truth/contacts'):
        assert all([c.finger for c in m.contacts] == [1, 2, 3] for m in decoded[topic])
        # The ball was held throughout: every finger in contact with a positive normal force.
        assert all(
            c.in_contact and c.force_contact.z > 0.0 for m in decoded[topic] for c in m.contacts
        ), topic
    for m in decoded['/sim/ground_truth/object_pose']:
        q = m.pose.orientation
        assert abs(math.sqrt(q.x**2 + q.y**2 + q.z**2 + q.w**2) - 1.0) < 1e-6
    forces = decoded['/cosam/grasp_forces']
    assert all(len(m.contact_forces) == 9 for m in forces)
    assert sum(m.feasible for m in forces) > 0.99 * len(forces)

    # The goal's path on /cosam/path: from the object pose at the goal to 10 mm above it.
    paths = [p for p in decoded['/cosam/path'] if len(p.configurations) > 1]
    assert len(paths) == 1, [len(p.configurations) for p in decoded['/cosam/path']]
    path = paths[0]
    assert list(path.joint_names) == JOINTS and path.sample_period == pytest.approx(0.002)
    first = position(path.configurations[0].object_pose)
    last = position(path.configurations[-1].object_pose)
    # The goal is relative to the frame `cosam goal` read, the path starts at the planner's
    # mean of 50 ms of frames: the settling ball may creep a few µm between the two.
    np.testing.assert_allclose(last - first, [0.0, 0.0, LIFT], atol=5e-5)
    assert all(
        len(c.contact_coordinates) == 15 and len(c.joint_positions) == 12
        for c in path.configurations
    )
    # The controller followed it and reported success; the ground truth agrees.
    statuses = [s for s in decoded['/cosam/status'] if s.path_id == path.path_id]
    done = [s for s in statuses if s.state == SUCCEEDED]
    assert done, {s.state for s in statuses}
    assert np.all(np.diff([s.progress for s in statuses]) >= -1e-9)
    k_done = stamp_ns(done[0])
    truth = {stamp_ns(m): m for m in decoded['/sim/ground_truth/object_pose']}
    assert np.linalg.norm(position(truth[k_done].pose) - last) < 1e-3
    return decoded


def near(messages: list, stamp: int) -> list:
    """The messages stamped within SCENE_WINDOW of `stamp`."""
    return [m for m in messages if abs(stamp_ns(m) - stamp) <= SCENE_WINDOW]


def check_scene(decoded: dict) -> None:
    """The recorded scene against the simulator's recorded state near each array's stamp:
    the hand's markers where MuJoCo puts hand.xml's visual geoms at a recorded joint state
    and the ball at a ground-truth pose (within 0.1 mm), the measured force arrows as long as
    a recorded contact force times force_scale, the ids stable."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(HAND_MJCF))
    data = mujoco.MjData(model)
    visual = [g for g in range(model.ngeom) if model.geom_group[g] == scene.VISUAL_GROUP]
    ids, next_id = [], 0  # each geom's marker: a capsule's is followed by its two spheres
    for g in visual:
        ids.append(next_id)
        next_id += 3 if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 1
    force_scale = yaml.safe_load(SCENE_CONFIG.read_text())['scene']['ros__parameters'][
        'force_scale'
    ]
    arrays = decoded['/cosam/scene']
    # The whole scene: the longest array, every namespace, each id once; every other array
    # holds some of its ids (the changed markers), or is the DELETEALL.
    keys = [(m.ns, m.id) for m in max(arrays, key=lambda a: len(a.markers)).markers]
    assert len(keys) == len(set(keys)) and {ns for ns, _ in keys} == set(scene.NAMESPACES)
    whole = [a for a in arrays if [(m.ns, m.id) for m in a.markers] == keys]
    assert len(whole) >= 3, len(arrays)
    assert all(
        {(m.ns, m.id) for m in a.markers} <= set(keys)
        for a in arrays
        if a.markers[0].action != Marker.DELETEALL
    )
    assert all(m.header.frame_id == 'world' for a in arrays for m in a.markers)
    # Every whole array whose inputs are in the recording: the scene takes the newest sample of
    # each input, at most SCENE_WINDOW older than its clock, so the recording must hold each
    # input from SCENE_WINDOW before the array's stamp on. The first array can be made before
    # the recorder's subscriptions are matched (once: a whole array at 12 ms of contacts from
    # 10 ms or so, the first recorded at 16 ms).
    inputs = [decoded[t] for t in SCENE_INPUTS]
    recorded_from = max(stamp_ns(messages[0]) for messages in inputs)
    checkable = [
        a
        for a in whole
        if stamp_ns(a.markers[0]) - SCENE_WINDOW >= recorded_from
        and all(near(messages, stamp_ns(a.markers[0])) for messages in inputs)
    ]
    assert len(checkable) >= len(whole) - 1 >= 2, (len(whole), len(checkable))
    for array in checkable:
        got = {(m.ns, m.id): m for m in array.markers}
        stamp = stamp_ns(array.markers[0])
        errors = []
        for joints in near(decoded['/hand/joint_states'], stamp):
            for name, value in zip(joints.name, joints.position, strict=True):
                data.qpos[model.joint(name).qposadr[0]] = value
            mujoco.mj_kinematics(model, data)
            errors.append(
                max(
                    np.linalg.norm(position(got[('hand', i)].pose) - data.geom_xpos[g])
                    for i, g in zip(ids, visual, strict=True)
                )
            )
        assert errors and min(errors) < TOLERANCE, errors
        ball = position(got[('object', 0)].pose)
        truth = near(decoded['/sim/ground_truth/object_pose'], stamp)
        assert min(np.linalg.norm(position(m.pose) - ball) for m in truth) < TOLERANCE
        for i in range(3):  # every finger touched throughout
            arrow = got[('measured_forces', i)]
            tail, head = (np.array([p.x, p.y, p.z]) for p in arrow.points)
            lengths = [
                force_scale * math.dist((0.0, 0.0, 0.0), as_vector(m.contacts[i].force_contact))
                for m in near(decoded['/hand/contacts'], stamp)
            ]
            assert min(abs(np.linalg.norm(head - tail) - v) for v in lengths) < 1e-9


def as_vector(v) -> tuple:
    return (v.x, v.y, v.z)


def check_plots(mcap: Path, out: Path, env: dict) -> None:
    """`cosam plot` draws the six figures into `out`, real (not blank) images."""
    plotted = run_cosam(['plot', str(mcap), '-o', str(out)], env, timeout=HANG_GUARD)
    assert plotted.returncode == 0, plotted.stderr
    assert sorted(plotted.stdout.split()) == sorted(str(out / n) for n in FIGURES)
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        rgb = np.asarray(image.imread(str(out / name)))[:, :, :3]
        not_white = float(np.mean(np.any(rgb < 245 / 255, axis=-1)))
        assert 0.01 < not_white < 0.9, (name, not_white)
