"""The §5 task with objects other than the paper's ball, every node given the same model file.

- A ball twice as heavy as the paper's with friction 0.5: the force optimiser raises the
  squeeze so that every desired force stays inside the design cone μ (1 − friction_margin),
  clear of the grasp monitor's limit; the ball is lifted 100 mm, never dropped, no safe hold.
- A smaller, lighter ball (30 mm, 50 g, μ 0.6): the same task end to end, and every node
  publishes that model on /cosam/model.
"""

import numpy as np
import pytest
from std_msgs.msg import String

from cosam_core.model import dump_model, load_model
from cosam_msgs.msg import ManipulationStatus
from cosam_ros import topics
from cosam_ros.model import parse_model_message
from graphutil import (
    CONTROLLER_NODES,
    check_lockstep_exact,
    log_text,
    nearest,
    running_graph,
    screw_path,
)

pytestmark = [pytest.mark.ros, pytest.mark.graph]

T0 = 0.002
LIFT = [0.0, 0.0, 0.1]  # the §5 screw [m]
DURATION, HOLD = 10.0, 1.0  # [s]


def friction_use(forces: np.ndarray) -> np.ndarray:
    """‖f_t‖ / f_n of contact forces (k, 3) [N] in their contact frames [-] (per unit μ)."""
    return np.linalg.norm(forces[:, :2], axis=1) / forces[:, 2]


def run_lift(tmp_path, model, composed=True, controller=None):
    """The §5 lift with `model` given to the simulator and the controller; (observer, k0,
    k_end, models heard on /cosam/model by node)."""
    model_file = str(dump_model(model, tmp_path / 'model.yaml'))
    given = {'model_file': model_file}
    # A long lockstep timeout: a slow machine's stall is not taken for a missing command.
    sim = {**given, 'lockstep_timeout': 30.0}
    with running_graph(
        tmp_path, sim=sim, controller={**given, **(controller or {})}, composed=composed
    ) as (observer, procs):
        heard = {}
        observer.ctx.node.create_subscription(
            String,
            topics.MODEL,
            lambda m: heard.update([parse_model_message(m)]),
            topics.LATCHED_MANY_QOS,
        )
        k0 = observer.latest_sample() + 25
        observer.path_pub.publish(
            screw_path(
                observer, k0, LIFT, DURATION, HOLD, contacts_free=True, mass=model.object.mass
            )
        )
        k_end = k0 + int(round((DURATION + HOLD) / T0))
        log = 'controller' if composed else 'compliant_motion_control'
        assert observer.wait_for_sample(k_end, timeout=1200.0), log_text(tmp_path, log)[-3000:]
        check_lockstep_exact(observer, k0)
    return observer, k0, k_end, heard


def assert_lifted(observer, k0, k_end):
    status = nearest(observer.status, k_end)
    assert status.state == ManipulationStatus.SUCCEEDED, status.reason
    error = observer.position(k_end) - observer.position(k0) - np.array(LIFT)
    assert np.linalg.norm(error) < 1e-3
    assert all(
        c.in_contact
        for k in range(k0, k_end + 1)
        if k in observer.contacts
        for c in observer.contacts[k].contacts
    ), 'a contact was lost'
    assert not any(
        s.state in (ManipulationStatus.SAFE_HOLD, ManipulationStatus.ABORTED)
        for s in observer.status.values()
    )


def test_a_heavier_less_grippy_ball_is_lifted_with_forces_clear_of_the_monitor(tmp_path):
    paper = load_model()
    model = paper.with_overrides({'object': {'mass': 2.0 * paper.object.mass, 'friction': 0.5}})
    observer, k0, k_end, _ = run_lift(tmp_path, model)
    assert_lifted(observer, k0, k_end)
    design = model.design_friction
    limit = model.grasp.friction_use_limit * model.object.friction
    desired = np.array(
        [np.asarray(m.contact_forces).reshape(3, 3) for m in observer.forces.values()]
    )
    assert all(m.feasible for m in observer.forces.values())
    # Every desired force inside the design cone, which lies inside the monitor's limit.
    assert np.max(friction_use(desired.reshape(-1, 3))) <= design + 1e-9
    assert design < limit
    # The squeeze rose where the weight needed it: some normal force above the floor.
    assert np.max(desired[:, :, 2]) > model.grasp.min_normal_force + 0.2


def test_a_smaller_lighter_ball_reaches_every_node_and_is_lifted(tmp_path):
    model = load_model().with_overrides(
        {'object': {'radius': 0.03, 'mass': 0.05, 'friction': 0.6}}
    )
    # Four controller processes, each given the model file.
    observer, k0, k_end, heard = run_lift(tmp_path, model, composed=False)
    assert_lifted(observer, k0, k_end)
    assert set(heard) == {'/simulator', *(f'/{n}' for n in CONTROLLER_NODES)}
    assert all(m == model for m in heard.values())
    # The contacts lie on the 30 mm ball: 30 mm from its centre (tip surface midway).
    contacts = nearest(observer.contacts, k_end).contacts
    centre = observer.position(k_end)
    distances = [
        np.linalg.norm(np.array([c.point_world.x, c.point_world.y, c.point_world.z]) - centre)
        for c in contacts
    ]
    np.testing.assert_allclose(distances, 0.03, atol=3e-4)
