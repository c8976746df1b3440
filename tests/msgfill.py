"""Fill any ROS message with deterministic, non-default values, and compare two messages.

Used to check that every field of every custom interface survives a trip between processes
(and later through MCAP files), without writing one test per field.
"""

import importlib
import re

import numpy as np

from cosam_msgs.msg import GraspConfiguration, GraspPath

_BOUNDED = re.compile(r'^(.*)\[(\d+)\]$')
_INTS = {
    'int8',
    'uint8',
    'int16',
    'uint16',
    'int32',
    'uint32',
    'int64',
    'uint64',
    'octet',
    'byte',
    'char',
}
_FLOATS = {'float', 'double', 'float32', 'float64'}


def _message_class(type_name: str):
    pkg, _, name = type_name.partition('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def _scalar(type_name: str, counter: list):
    counter[0] += 1
    c = counter[0]
    if type_name in _FLOATS:
        return 0.25 * c + 0.5
    if type_name in _INTS:
        return c % 3 + 1
    if type_name == 'boolean':
        return c % 2 == 0
    if type_name in ('string', 'wstring') or type_name.startswith('string<'):
        return f'value-{c}'
    return None


def fill_message(msg, counter: list = None):
    """Set every field of `msg` (recursively) to a distinct value; returns `msg`."""
    counter = counter if counter is not None else [0]
    for field, type_name in msg.get_fields_and_field_types().items():
        match = _BOUNDED.match(type_name)
        if type_name.startswith('sequence<'):
            inner = type_name[len('sequence<') : -1].split(',')[0]
            setattr(msg, field, [_element(inner, counter) for _ in range(2)])
        elif match:
            inner, size = match.group(1), int(match.group(2))
            values = [_element(inner, counter) for _ in range(size)]
            if inner in _FLOATS:
                values = np.array(values, dtype=float)
            setattr(msg, field, values)
        else:
            value = _scalar(type_name, counter)
            if value is None:
                fill_message(getattr(msg, field), counter)
            else:
                setattr(msg, field, value)
    return msg


def _element(type_name: str, counter: list):
    value = _scalar(type_name, counter)
    if value is None:
        return fill_message(_message_class(type_name)(), counter)
    return value


def messages_equal(a, b) -> bool:
    """Field-by-field equality of two messages (numpy arrays compared element-wise)."""
    if type(a) is not type(b):
        return False
    for field in a.get_fields_and_field_types():
        va, vb = getattr(a, field), getattr(b, field)
        if hasattr(va, 'get_fields_and_field_types'):
            if not messages_equal(va, vb):
                return False
        elif (
            isinstance(va, (list, tuple, np.ndarray))
            or hasattr(va, '__len__')
            and not isinstance(va, str)
        ):
            if len(va) != len(vb):
                return False
            for ea, eb in zip(va, vb, strict=True):
                if hasattr(ea, 'get_fields_and_field_types'):
                    if not messages_equal(ea, eb):
                        return False
                elif ea != eb:
                    return False
        elif va != vb:
            return False
    return True


def random_grasp_path(
    rng: np.random.Generator, count: int, frame_id: str, patches: list
) -> GraspPath:
    """A cosam_msgs/GraspPath of `count` configurations of random values (unit quaternions),
    the hand's twelve joint names; patches: the object patches of the configurations in turn
    (empty: none)."""
    msg = GraspPath(path_id=int(rng.integers(1, 1000)), sample_period=0.002, contacts_free=True)
    msg.header.frame_id = frame_id
    msg.start_time.sec, msg.start_time.nanosec = 2, 4_000_000
    msg.joint_names = [f'finger{i}_joint{j}' for i in range(1, 4) for j in range(4)]
    for k in range(count):
        c = GraspConfiguration()
        p, o = c.object_pose.position, c.object_pose.orientation
        p.x, p.y, p.z = rng.normal(size=3)
        q = rng.normal(size=4)
        o.x, o.y, o.z, o.w = q / np.linalg.norm(q)
        c.contact_coordinates = rng.normal(size=15).tolist()
        c.joint_positions = rng.normal(size=12).tolist()
        w = c.object_wrench
        w.force.x, w.force.y, w.force.z = rng.normal(size=3)
        w.torque.x, w.torque.y, w.torque.z = rng.normal(size=3)
        c.object_patches = patches[k % len(patches)] if patches else []
        msg.configurations.append(c)
    return msg
