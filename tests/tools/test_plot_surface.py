"""`cosam plot`'s contacts on the object's own surface, for every shape: recordings written
with the project's MCAP writer of three contacts sliding along known chart paths of the egg,
the standing capsule and the rounded box of tests/models.py (and the ball) while the object
rises 20 mm and turns 30° about z. The contacts' patches and chart coordinates are recovered
from the recorded world points and object pose, the squeeze balance follows them, the figure
shows every finger's path, and the ball's latitude/longitude figure is left to the ball."""

import math

from geometry_msgs.msg import PoseStamped
from matplotlib import image
import numpy as np
import pinocchio as pin
import pytest
from toolutil import RecordingWriter

from cosam_cli import plot_surface
from cosam_cli import recording as rec
from cosam_cli.plot import SURFACE_PATHS_FIGURE, plot_recording
from cosam_core.grasp_quality import squeeze_balance
from cosam_core.model import dump_model, load_model
from cosam_msgs.msg import Contact, ContactArray
from cosam_ros import topics
from cosam_ros.conversions import time_from_sample
from models import SHAPE_GRASPS

PERIOD_NS = 20_000_000  # [ns] between recorded samples
SAMPLES = 60
RISE = 0.02  # [m] over the recording
TURN = math.radians(30.0)  # [rad] about z over the recording
START = np.array([0.0, 0.0, 0.09])  # [m] object centre at the first sample
FINGER_RGB = ((31, 119, 180), (255, 127, 14), (44, 160, 44))  # tab:blue, orange, green
# Each finger's chart path: from its grasp's α_o, this far along (α₁, α₂) over the recording
# [chart units]; the rounded box's edge contact (finger 3) goes past the edge onto a face.
SWEEPS = {
    'ball': np.array([[0.2, 0.0], [0.0, -0.3], [-0.2, 0.3]]),
    'egg': np.array([[0.3, 0.0], [0.0, -0.3], [-0.2, 0.3]]),
    'capsule': np.array([[0.02, 0.0], [-0.01, 0.2], [0.0, 0.4]]),
    'rounded_box': np.array([[0.01, 0.01], [-0.01, 0.01], [0.0, 1.6]]),
}
GRASPS = {'ball': ({'shape': 'sphere', 'radius': 0.05}, SHAPE_GRASPS['egg'][1], (0,) * 3)}
GRASPS.update(SHAPE_GRASPS)


def object_pose(k: int) -> pin.SE3:
    s = k / (SAMPLES - 1)
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, TURN * s), START + [0.0, 0.0, RISE * s])


def chart_paths(surface, name: str) -> tuple:
    """(patches (N, 3), α (N, 3, 2), points in the object frame (N, 3, 3)) of the fingers'
    paths, continued across seams where they leave their patch."""
    _, eta, patches = GRASPS[name]
    patch_of = np.zeros((SAMPLES, 3), dtype=int)
    alpha = np.zeros((SAMPLES, 3, 2))
    points = np.zeros((SAMPLES, 3, 3))
    for k in range(SAMPLES):
        for i in range(3):
            target = eta[i, :2] + SWEEPS[name][i] * k / (SAMPLES - 1)
            crossed = surface.continue_contact(patches[i], target)
            patch_of[k, i], alpha[k, i] = crossed.patch, crossed.alpha
            points[k, i] = surface.patches[crossed.patch].point(crossed.alpha)
    return patch_of, alpha, points


def write_recording(path, surface, name: str) -> None:
    storage = RecordingWriter(path)

    def write(topic: str, type_name: str, msg, k: int) -> None:
        storage.write(topic, type_name, msg, k * PERIOD_NS)

    patches, _, points = chart_paths(surface, name)
    for k in range(SAMPLES):
        stamp = time_from_sample(k, PERIOD_NS)
        T_world_object = object_pose(k)
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = stamp, topics.WORLD_FRAME
        q = pin.Quaternion(T_world_object.rotation)
        c = T_world_object.translation
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, c)
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = float(q.x), float(q.y), float(q.z), float(q.w)
        write(topics.GROUND_TRUTH_OBJECT_POSE, 'geometry_msgs/msg/PoseStamped', pose, k)
        array = ContactArray()
        array.header.stamp, array.header.frame_id, array.sample = stamp, topics.WORLD_FRAME, k
        for i in range(3):
            contact = Contact(finger=i + 1, in_contact=True)
            p_world = T_world_object.act(points[k, i])
            contact.point_world.x, contact.point_world.y, contact.point_world.z = map(
                float, p_world
            )
            normal = -T_world_object.rotation @ surface.patches[patches[k, i]].normal(
                surface.closest_point(points[k, i]).alpha
            )
            n = contact.normal_world
            n.x, n.y, n.z = map(float, normal)
            contact.force_contact.z = 1.0
            array.contacts.append(contact)
        write(topics.CONTACTS, 'cosam_msgs/msg/ContactArray', array, k)
    storage.close()


def shape_model(tmp_path, name: str):
    model = load_model().with_overrides({'object': GRASPS[name][0]})
    return model, dump_model(model, tmp_path / f'{name}.yaml')


@pytest.mark.parametrize('name', list(GRASPS))
def test_the_contacts_are_found_on_their_patches_and_charted(tmp_path, name):
    model, model_file = shape_model(tmp_path, name)
    surface = model.object.surface()
    recording = tmp_path / f'{name}.mcap'
    write_recording(recording, surface, name)
    patches, alpha, points = chart_paths(surface, name)
    if name == 'rounded_box':
        assert len(set(patches[:, 2])) >= 2  # the edge contact crossed onto a face

    written, notes = plot_recording(recording, tmp_path, model_file)

    # The recovered paths: the generated chart coordinates on the generated patches.
    raw = rec.read_raw(recording, rec.TOPICS)
    contacts = rec.contacts_series(rec.Decoded(raw.messages[rec.CONTACTS], [], rec.CONTACTS))
    truth = rec.pose_series(rec.Decoded(raw.messages[rec.TRUTH_POSE], [], rec.TRUTH_POSE))
    paths = plot_surface.surface_paths(
        surface, contacts.times, contacts.points, contacts.in_contact, truth
    )
    assert paths.points == pytest.approx(points, abs=1e-12)
    same = paths.patches == patches
    assert same.mean() > 0.9  # a point on a seam may be found on either patch
    assert paths.alpha[same] == pytest.approx(alpha[same], abs=1e-7)
    quality = plot_surface.squeeze_balance_series(paths, model.object.bounding_radius)
    k = SAMPLES // 2
    assert quality[k] == pytest.approx(
        squeeze_balance(paths.points[k], paths.normals[k], model.object.bounding_radius)
    )

    figure = tmp_path / SURFACE_PATHS_FIGURE
    assert figure in written, notes
    rgb = (image.imread(figure)[:, :, :3] * 255).round().astype(int)
    for colour in FINGER_RGB:
        share = np.mean(np.all(np.abs(rgb - np.array(colour)) <= 12, axis=-1))
        assert share > 2e-4, (colour, share)
    assert tmp_path / 'grasp_quality.png' in written
    fig7 = tmp_path / 'fig7_contact_trajectories.png'
    if name == 'ball':
        assert fig7 in written
    else:
        assert fig7 not in written
        assert any(
            'figure 7 (contact trajectories) skipped' in note and SURFACE_PATHS_FIGURE in note
            for note in notes
        ), notes


@pytest.mark.parametrize('name', list(GRASPS))
def test_the_3d_view_grid_lies_on_the_surface(name):
    surface = load_model().with_overrides({'object': GRASPS[name][0]}).object.surface()
    grid = plot_surface.surface_grid(surface)
    assert max(abs(surface.signed_distance(p)) for p in grid.reshape(-1, 3)) < 1e-9
