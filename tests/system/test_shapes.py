"""Objects beyond the ball, end to end (tier 3): the run script's shape scenarios with all six
nodes and the scene node in lockstep, the controller composed, recording.

- `egg`: an ellipsoid 60 × 60 × 84 mm lifted 60 mm and turned 30° about z;
- `capsule`: a capsule standing on end lifted 40 mm while its contacts roll round its side;
- `rounded_box`: a rounded box held on three vertical edges lifted 30 mm while the contacts
  roll round the edges.

Each goal SUCCEEDED; the object's true pose at the end within 1 mm and 2° of the path's
goal, and the object raised by the scenario's lift (within 1 mm) from where the path started;
never dropped, every tip in contact at every sample; the lockstep exact from ready; the grasp
quality (the squeeze balance, /cosam/status) higher at the end than at the start; the contacts
rolled (some α_o angle changed by more than 10°) and, on the capsule and the rounded box, on
the patches the scenario is about at every sample.
"""

import json

import numpy as np
import pinocchio as pin
import pytest
from runutil import run_script
from toolutil import log_text

from cosam_cli import recording as rec
from cosam_core.contact_kinematics import wrap_angle
from rosutil import wait_for

pytestmark = [pytest.mark.ros, pytest.mark.graph]

HANG_GUARD = 900.0  # [s] wall: a hang guard only, never a speed assertion
GOAL_POSITION_TOLERANCE = 1e-3  # [m]
GOAL_TURN_TOLERANCE = np.radians(2.0)  # [rad]
LIFTS = {'egg': 0.06, 'capsule': 0.04, 'rounded_box': 0.03}  # the scenarios' goals [m] along z
# The patches the contacts stay on: the capsule's side (0), the rounded box's vertical edges
# (14–17); the egg has one chart.
PATCHES = {'capsule': {0}, 'rounded_box': {14, 15, 16, 17}}
ROLLED = np.radians(10.0)  # [rad] least change of some contact's α_o angle (longitude / φ)


def se3(pose) -> pin.SE3:
    q = pose.orientation
    rotation = pin.Quaternion(q.w, q.x, q.y, q.z).toRotationMatrix()
    return pin.SE3(rotation, np.array([pose.position.x, pose.position.y, pose.position.z]))


@pytest.fixture(scope='module', params=sorted(LIFTS))
def shape_run(request, tmp_path_factory) -> dict:
    """The scenario run to its end: its summary and the recording's decoded topics."""
    name = request.param
    tmp_path = tmp_path_factory.mktemp(name)
    with run_script(tmp_path, '--scenario', name, '--composed', '--no-plot') as (proc, log, _, d):
        assert wait_for(lambda: proc.poll() is not None, HANG_GUARD), log_text(log)[-4000:]
        assert proc.returncode == 0, log_text(log)[-4000:]
    summary = json.loads((d / 'summary.json').read_text())
    topics = (rec.STATUS, rec.PATH, rec.TRUTH_POSE, rec.TRUTH_CONTACTS)
    raw = rec.read_raw(d / 'recording.mcap', topics)
    assert raw.damage is None, raw.damage
    notes = []
    decoded = {t: rec.Decoded(raw.messages.get(t, []), notes, t) for t in topics}
    assert not notes, notes
    return {'name': name, 'summary': summary, 'decoded': decoded, 'log': log_text(log)}


def test_the_goal_succeeds_and_the_object_ends_at_it(shape_run):
    summary, decoded = shape_run['summary'], shape_run['decoded']
    assert summary['result']['code'] == 'SUCCEEDED', summary['result']
    paths = decoded[rec.PATH].messages
    assert len(paths) == 1 and paths[0].configurations
    goal = se3(paths[0].configurations[-1].object_pose)
    end = se3(decoded[rec.TRUTH_POSE].messages[-1].pose)
    position = float(np.linalg.norm(end.translation - goal.translation))
    turn = float(np.linalg.norm(pin.log3(goal.rotation.T @ end.rotation)))
    print(f'{shape_run["name"]}: {1e3 * position:.3f} mm, {np.degrees(turn):.3f} deg from goal')
    assert position < GOAL_POSITION_TOLERANCE and turn < GOAL_TURN_TOLERANCE
    truth = decoded[rec.TRUTH_POSE]
    started = paths[0].start_time.sec + 1e-9 * paths[0].start_time.nanosec
    start = se3(truth.messages[int(np.searchsorted(truth.times, started))].pose)
    raised = end.translation - start.translation
    assert abs(raised[2] - LIFTS[shape_run['name']]) < GOAL_POSITION_TOLERANCE, raised
    assert np.linalg.norm(raised[0:2]) < GOAL_POSITION_TOLERANCE, raised
    if shape_run['name'] == 'egg':  # the 30° turn about z of the goal was made
        start = se3(decoded[rec.TRUTH_POSE].messages[0].pose)
        turned = pin.log3(start.rotation.T @ end.rotation)
        assert abs(np.degrees(turned[2]) - 30.0) < 2.0, np.degrees(turned)


def test_the_object_is_never_dropped_and_the_lockstep_is_exact(shape_run):
    summary = shape_run['summary']
    assert summary['dropped_at'] is None and summary['contact_events'] == []
    assert summary['contact_samples_missed'] == 0 and summary['lockstep_timeouts'] == 0
    contacts = rec.contacts_series(shape_run['decoded'][rec.TRUTH_CONTACTS])
    assert contacts is not None and contacts.in_contact.all()
    assert 'Traceback' not in shape_run['log']


def test_the_grasp_quality_rises_and_the_contacts_are_on_their_patches(shape_run):
    decoded = shape_run['decoded']
    quality = np.array([m.grasp_quality for m in decoded[rec.STATUS].messages])
    print(f'{shape_run["name"]}: squeeze balance {quality[0]:.4f} -> {quality[-1]:.4f}')
    assert quality[-1] > quality[0] and quality[-1] > 0.99
    contacts = decoded[rec.TRUTH_CONTACTS].messages
    first, last = contacts[0].contacts, contacts[-1].contacts
    turned = [
        abs(float(wrap_angle(b.contact_coordinates[1] - a.contact_coordinates[1])))
        for a, b in zip(first, last, strict=True)
    ]
    assert max(turned) > ROLLED, np.degrees(turned)
    if shape_run['name'] in PATCHES:
        patches = {int(c.object_patch) for m in contacts for c in m.contacts}
        assert patches <= PATCHES[shape_run['name']], patches
