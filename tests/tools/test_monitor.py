"""The run script's monitor (`cosam_cli.monitor`): contact events from every sample though it
takes its messages only once a tick, the newest status and /clock for the status line and the
summary, contact flags read from the CDR bytes exactly as rclpy decodes them."""

from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import pinocchio as pin
import pytest
import rclpy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from cosam_cli.monitor import (
    CONTACT_QUEUE_DEPTH,
    ContactFlags,
    ContactSample,
    Monitor,
    Watch,
    state_name,
)
from cosam_cli.scenario import load_scenario
from cosam_cli.summary import RunReport, summary_lines
from cosam_core.grasp_quality import squeeze_balance_in_coordinates, triangle_quality
from cosam_core.model import load_model
from cosam_msgs.msg import Contact, ContactArray, ManipulationStatus
from cosam_ros import topics
from cosam_ros.conversions import point, time_from_sample, vector3
from cosam_sim.command_timing import CommandTimingReport
from cosam_sim.diagnostics import lockstep_status, realtime_status
import graphutil
from models import SHAPE_GRASPS
from rosutil import next_domain_id

T0_NS = 2_000_000
HANG_GUARD = 60.0  # [s] wall; not a speed assertion


def contacts_message(sample: int, touching=(True, True, True), frame: str = 'world'):
    msg = ContactArray(sample=sample)
    msg.header.stamp = time_from_sample(sample, T0_NS)
    msg.header.frame_id = frame
    for finger, in_contact in enumerate(touching, start=1):
        c = Contact(finger=finger, in_contact=in_contact)
        c.point_world.x, c.force_contact.z = 0.01 * finger, 0.5 * finger
        c.contact_coordinates = [0.1 * finger] * 5
        msg.contacts.append(c)
    return msg


@pytest.mark.parametrize('frame', ['', 'w', 'world', 'palm_0', 'a_longer_frame_name'])
@pytest.mark.parametrize('fingers', [0, 1, 2, 3])
def test_contact_flags_read_from_the_cdr_bytes_as_rclpy_decodes_them(frame, fingers):
    """Every alignment of the contacts (the frame id's length moves them) and any number."""
    reader = ContactFlags()
    touching = [True, False, True][:fingers]
    for sample in (7, 8):
        data = serialize_message(contacts_message(sample, touching, frame))
        read = reader.read(data)
        assert reader.exact
        assert read == ContactSample(
            sample * 0.002, sample, tuple((i + 1, t) for i, t in enumerate(touching))
        )
        assert reader._parse(data) == read  # the CDR reading itself, not the check


def test_contact_flags_fall_back_to_rclpy_when_the_reading_differs():
    """A reading that disagrees with rclpy on the first message is never used."""
    reader = ContactFlags()
    layout = reader._layout  # the Contact fields' layout (cosam_ros.conversions)
    layout._layout = [('in_contact', [1]), ('finger', [1])] + layout._layout[2:]  # swapped
    data = serialize_message(contacts_message(3, (True, False, True)))
    assert reader.read(data).fingers == ((1, True), (2, False), (3, True))
    assert not reader.exact
    assert reader.read(serialize_message(contacts_message(4, (False, True, True)))).fingers == (
        (1, False),
        (2, True),
        (3, True),
    )


def samples(touching_by_sample: dict, first: int, last: int) -> list:
    return [
        ContactSample(
            k / 500,
            k,
            tuple((f, t) for f, t in enumerate(touching_by_sample.get(k, (True, True, True)), 1)),
        )
        for k in range(first, last + 1)
    ]


def rounded(events: list) -> list:
    """Events with their times [s] to the µs."""
    return [(round(t, 6), text) for t, text in events]


def test_watch_sees_a_loss_of_one_sample_and_the_drop():
    watch = Watch(load_model().object)
    stream = samples(
        {5: (True, False, True), 9: (True, False, False), 10: (True, False, False)}, 1, 12
    )
    stream.insert(3, stream[2])  # sample 3 re-published by a waiting simulator
    for sample in stream:
        watch.observe(sample)
    assert rounded(watch.events) == [
        (0.010, 'finger 2 lost contact'),
        (0.012, 'finger 2 touched again'),
        (0.018, 'finger 2 lost contact'),
        (0.018, 'finger 3 lost contact'),
        (0.018, 'ball dropped (1 finger(s) in contact)'),
        (0.022, 'finger 2 touched again'),
        (0.022, 'finger 3 touched again'),
    ]
    assert watch.dropped_at == 0.018 and watch.samples_missed == 0
    watch.observe(samples({}, 20, 20)[0])  # 13..19 not seen
    assert watch.samples_missed == 7
    watch.observe(samples({}, 1, 1)[0])  # a restarted simulator: no gap
    assert watch.samples_missed == 7


class LatestOnly:
    """A monitor that holds only its newest messages (`Monitor.latest`), the object pose as
    the ground truth's."""

    centre_key = 'truth_pose'

    def __init__(self, **latest):
        self.messages = latest

    def latest(self, key: str):
        return self.messages.get(key)


def contacts_on(surface, patches_alpha, centre, R=None) -> ContactArray:
    """Contacts at (patch, α) of `surface`, the object at `centre` [m] turned by R (None:
    not turned)."""
    R = np.eye(3) if R is None else R
    msg = ContactArray()
    for finger, (patch, alpha) in enumerate(patches_alpha, start=1):
        geometry = surface.patches[patch].geometry(np.array(alpha))
        c = Contact(finger=finger, in_contact=True)
        c.point_world = point(centre + R @ geometry.point)
        c.normal_world = vector3(-R @ geometry.frame[:, 2])
        msg.contacts.append(c)
    return msg


def test_the_quality_from_the_contacts_is_the_triangles_on_the_ball_else_the_squeeze_balance():
    centre = np.array([0.01, -0.02, 0.1])
    pose = PoseStamped()
    pose.pose.position = point(centre)
    # The ball: footnote 1's triangle quality of the contact points.
    ball = load_model().object
    on_ball = [(0, (0.0, v)) for v in np.radians([170.0, -50.0, 20.0])]
    contacts = contacts_on(ball.surface(), on_ball, centre)
    points = np.array(
        [[c.point_world.x, c.point_world.y, c.point_world.z] for c in contacts.contacts]
    )
    quality = Watch(ball).quality_from_contacts(LatestOnly(contacts=contacts))
    assert quality == pytest.approx(triangle_quality(points, ball.radius))
    # The egg: the squeeze balance about its centre, which needs the object's pose (not its
    # orientation: the egg turned 40° about a tilted axis gives the same).
    egg = load_model().with_overrides({'object': SHAPE_GRASPS['egg'][0]}).object
    on_egg = [(0, (0.2, v)) for v in np.radians([170.0, -50.0, 20.0])]
    expected, _ = squeeze_balance_in_coordinates(egg.surface(), on_egg, egg.bounding_radius)
    assert 0.0 < expected < 1.0
    watch = Watch(egg)
    turned = pin.exp3(np.radians(40.0) * np.array([0.6, 0.0, 0.8]))
    for R in (np.eye(3), turned):
        contacts = contacts_on(egg.surface(), on_egg, centre, R)
        quality = watch.quality_from_contacts(LatestOnly(contacts=contacts, truth_pose=pose))
        assert quality == pytest.approx(expected, abs=1e-12)
    assert watch.quality_from_contacts(LatestOnly(contacts=contacts)) is None


def test_summary_names_contact_samples_not_seen():
    model = load_model()
    report = RunReport(
        load_scenario('sim_only'),
        Path('run'),
        'lockstep',
        False,
        1.0,
        model,
        Path('run/model.yaml'),
    )
    assert 'not seen' not in '\n'.join(summary_lines(report, [], []))
    report.contact_samples_missed = 3
    text = '\n'.join(summary_lines(report, [], []))
    assert (
        'drops: no drop (3 samples of the contacts not seen: events in them may be '
        'missing)' in text
    ), text


@pytest.mark.ros
def test_monitor_takes_every_contact_sample_and_the_newest_status_once_a_tick():
    """A peer publishes 300 samples (a one-sample loss of finger 2, then the drop), /clock and
    a status per sample, all between two takes of the monitor: the monitor's executor never
    runs the per-sample subscriptions, one take gets every contact sample and the newest
    status and clock, and the watch reports the loss, its end and the drop."""
    domain_id = next_domain_id()
    peer = graphutil.TestContext(domain_id, 'monitor_peer')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    monitor = Monitor(True, False, load_model(), context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(monitor)
    try:
        node = peer.node
        contacts_pub = node.create_publisher(
            ContactArray, topics.GROUND_TRUTH_CONTACTS, topics.SENSOR_QOS
        )
        clock_pub = node.create_publisher(Clock, topics.CLOCK, topics.CLOCK_QOS)
        status_pub = node.create_publisher(ManipulationStatus, topics.STATUS, topics.SENSOR_QOS)
        watch = Watch(load_model().object)
        # Until both ends have matched: sample 1 again and again (a re-published sample is
        # no new sample to the watch) until the monitor has it.
        deadline = time.monotonic() + HANG_GUARD
        while watch.last_sample != 1 and time.monotonic() < deadline:
            contacts_pub.publish(contacts_message(1))
            executor.spin_once(timeout_sec=0.05)
            monitor.take()
            watch.watch_contacts(monitor)
        assert watch.last_sample == 1
        while (
            min(p.get_subscription_count() for p in (clock_pub, status_pub)) < 1
            and time.monotonic() < deadline
        ):
            executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)  # the readers' ends of /clock and the status match too
        count = 300
        assert count < CONTACT_QUEUE_DEPTH
        for k in range(2, count + 1):
            touching = (
                (True, False, True)
                if k == 100
                else (False, True, False)
                if k >= 250
                else (True, True, True)
            )
            contacts_pub.publish(contacts_message(k, touching))
            clock_pub.publish(Clock(clock=time_from_sample(k, T0_NS)))
            state = ManipulationStatus.SUCCEEDED if k == count else ManipulationStatus.EXECUTING
            status = ManipulationStatus(
                state=state, sample=k, progress=k / count, reason=f'sample {k}'
            )
            status.header.stamp = time_from_sample(k, T0_NS)
            status_pub.publish(status)
        # The executor serves the rest; a per-sample subscription run by it would raise.
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        deadline = time.monotonic() + HANG_GUARD
        while watch.last_sample != count and time.monotonic() < deadline:
            monitor.take()
            watch.watch_contacts(monitor)
            time.sleep(0.05)
        assert watch.last_sample == count and watch.samples_missed == 0
        assert rounded(watch.events) == [
            (0.200, 'finger 2 lost contact'),
            (0.202, 'finger 2 touched again'),
            (0.500, 'finger 1 lost contact'),
            (0.500, 'finger 3 lost contact'),
            (0.500, 'ball dropped (1 finger(s) in contact)'),
        ]
        final = monitor.latest('status')
        assert final.sample == count and state_name(final.state) == 'SUCCEEDED'
        assert monitor.sim_time() == pytest.approx(count * 0.002)
        assert 'SUCCEEDED 100%' in watch.status_text(monitor)
        assert monitor.latest('truth_contacts').sample == count
    finally:
        executor.shutdown()
        monitor.destroy_node()
        rclpy.try_shutdown(context=context)
        peer.close()


@pytest.mark.ros
def test_monitor_keeps_the_real_time_simulators_newest_command_timing():
    """The simulator's latched real-time status on /diagnostics (published before the monitor
    exists, as it may be) reaches the monitor; a lockstep status beside it leaves it be."""
    domain_id = next_domain_id()
    peer = graphutil.TestContext(domain_id, 'diagnostics_peer')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    monitor = None
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    try:
        publisher = peer.node.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, topics.LATCHED_QOS
        )
        timing = CommandTimingReport(120, 30, 0.004, 0.009)
        lockstep = lockstep_status(0, 'simulator')
        real_time = realtime_status(timing, 0.01, 'simulator')
        publisher.publish(DiagnosticArray(status=[lockstep, real_time]))
        monitor = Monitor(True, False, load_model(), context=context)
        executor.add_node(monitor)
        deadline = time.monotonic() + HANG_GUARD
        while monitor.command_timing is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert monitor.command_timing == timing
        assert monitor.lockstep.heard and monitor.lockstep.total == 0
    finally:
        executor.shutdown()
        if monitor is not None:
            monitor.destroy_node()
        rclpy.try_shutdown(context=context)
        peer.close()
