"""A graph whose nodes were given different models refuses to work: the simulator with the
default model, the controller nodes told the ball weighs more. Each side logs one line naming
the difference, the controller stops answering samples and the simulator stops taking
commands: the lockstep loop stops and the servos hold the initial grasp."""

import contextlib
import re

import pytest

from cosam_core.model import dump_model, load_model
from cosam_ros import topics
import graphutil
from graphutil import (
    GraphObserver,
    composed_controller,
    controller_nodes,
    log_text,
    simulator_node,
)
from rosutil import isolated_env, managed_process, next_domain_id

pytestmark = [pytest.mark.ros, pytest.mark.graph]

HANG_GUARD = 120.0  # [s] wall: a hang guard, not a speed assertion
MISMATCH = re.compile(
    r'model mismatch: /\w+ has object\.mass [0-9.]+, here [0-9.]+ \(every '
    r'node must get the same model_file\)'
)


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_nodes_given_different_models_refuse_with_the_difference_named(tmp_path, composed):
    default = load_model()
    heavier = dump_model(
        default.with_overrides({'object': {'mass': 2 * default.object.mass}}),
        tmp_path / 'heavier.yaml',
    )
    given = {'model_file': str(heavier)}
    controllers = [composed_controller(**given)] if composed else controller_nodes(**given)
    domain_id = next_domain_id()
    env = isolated_env(domain_id)
    with contextlib.ExitStack() as stack:
        ctx = graphutil.TestContext(domain_id)
        stack.callback(ctx.close)
        observer = GraphObserver(ctx)
        names = [name for name, _ in controllers] + ['simulator']
        for name, command in [*controllers, simulator_node(lockstep_timeout=0.0)]:
            stack.enter_context(managed_process(command, env, tmp_path / f'{name}.log'))
        control_log = 'controller' if composed else 'compliant_motion_control'
        refused = ctx.spin_until(
            lambda: all(
                MISMATCH.search(log_text(tmp_path, n)) for n in ('simulator', control_log)
            ),
            HANG_GUARD,
        )
        assert refused, {n: log_text(tmp_path, n)[-1500:] for n in names}
        # The loop stopped: the simulator takes no command (a sample or two may have been
        # answered before the models were heard), and the ball stays held.
        stopped_at = observer.latest_sample()
        ctx.spin_until(lambda: False, 2.0)
        assert observer.latest_sample() == stopped_at
        assert stopped_at < 10
        publishers = len(names) + (3 if composed else 0)
        assert ctx.spin_until(
            lambda: ctx.node.count_publishers(topics.MODEL) == publishers, HANG_GUARD
        ), ctx.node.count_publishers(topics.MODEL)
    simulator = log_text(tmp_path, 'simulator')
    # One line announces the mismatch; a command that came after it is refused with the reason
    # repeated ('joint command ignored: model mismatch: ...', throttled), which is not counted.
    announced = re.findall(r'\]: ' + MISMATCH.pattern, simulator)
    assert len(announced) == 1, simulator
    assert f'object.mass {2 * default.object.mass}, here {default.object.mass}' in simulator
