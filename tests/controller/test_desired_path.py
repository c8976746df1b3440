"""cosam_controller.messages.desired_path: a path read from its bytes (cosam_ros.grasp_path)
and the same path as a message become the same DesiredPath; a path that does not fit the graph
is refused either way with the same reason."""

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from cosam_controller.messages import desired_path
from cosam_core.exceptions import InvalidInputError
from cosam_ros.grasp_path import GraspPathReader
from msgfill import random_grasp_path

T0_NS = 2_000_000
JOINTS = [f'finger{i}_joint{j}' for i in range(1, 4) for j in range(4)]


def path_message(patches=()):
    msg = random_grasp_path(np.random.default_rng(4), 9, 'world', list(patches))
    assert list(msg.joint_names) == JOINTS
    return msg


@pytest.mark.parametrize('patches', [(), ([0, 1, 2],), ([1, 1, 1], [])])
def test_a_path_from_its_bytes_is_the_path_from_its_message(patches):
    msg = path_message(patches)
    a = desired_path(GraspPathReader().read(serialize_message(msg)), T0_NS, JOINTS)
    b = desired_path(msg, T0_NS, JOINTS)
    assert (a.path_id, a.start_sample, a.contacts_free) == (b.path_id, b.start_sample, True)
    assert a.start_sample == 1002
    assert all(
        np.array_equal(x.homogeneous, y.homogeneous) for x, y in zip(a.poses, b.poses, strict=True)
    )
    for name in ('contact_coordinates', 'joint_positions', 'wrenches'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.object_patches == b.object_patches
    assert (a.object_patches is None) == (not any(map(any, patches)))


@pytest.mark.parametrize(
    'change, reason',
    [
        ('period', 'sampled at'),
        ('names', 'joint names'),
        ('eta', 'wrong number of coordinates'),
        ('patches', 'object patches, not 3'),
        ('quaternion', 'quaternion'),
        ('empty', 'no configurations'),
    ],
)
def test_a_path_that_does_not_fit_is_refused_from_bytes_and_message_alike(change, reason):
    msg = path_message()
    if change == 'period':
        msg.sample_period = 0.001
    elif change == 'names':
        msg.joint_names = JOINTS[::-1]
    elif change == 'eta':
        msg.configurations[3].contact_coordinates = [0.0] * 10
    elif change == 'patches':
        msg.configurations[2].object_patches = [0, 1]
    elif change == 'quaternion':
        msg.configurations[5].object_pose.orientation.w = 7.0
    else:
        msg.configurations = []
    for path in (msg, GraspPathReader().read(serialize_message(msg))):
        with pytest.raises(InvalidInputError, match=reason):
            desired_path(path, T0_NS, JOINTS)
