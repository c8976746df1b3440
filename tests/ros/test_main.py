"""cosam_ros.main: a shutdown by signal ends a spin quietly, whenever it lands."""

import threading

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions

from cosam_ros.main import until_shutdown

pytestmark = pytest.mark.ros

SHUTDOWNS = 100  # racing shutdowns of a busy executor (the race hit 1 in 33 on a loaded CPU)


def new_context() -> Context:
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    return context


def wait_set_error(context: Context) -> RuntimeError:
    """The error rclpy raises when an executor builds its wait set on a shut-down context."""
    with pytest.raises(RuntimeError) as info:
        _rclpy.WaitSet(0, 1, 0, 0, 0, 0, context.handle)
    return info.value


def test_the_error_of_a_shut_down_context_is_a_normal_end():
    context = new_context()
    context.shutdown()
    error = wait_set_error(context)
    assert 'context is not valid' in str(error)
    with until_shutdown(context):
        raise error


def test_a_runtime_error_on_a_live_context_propagates():
    context = new_context()
    try:
        with pytest.raises(RuntimeError, match='a real failure'):
            with until_shutdown(context):
                raise RuntimeError('a real failure')
    finally:
        context.try_shutdown()


@pytest.mark.parametrize('exception', [KeyboardInterrupt, ExternalShutdownException])
def test_ctrl_c_and_external_shutdown_end_quietly(exception):
    with until_shutdown(Context()):
        raise exception()


def test_other_exceptions_propagate():
    with pytest.raises(ValueError):
        with until_shutdown(Context()):
            raise ValueError('not a shutdown')


def test_a_shutdown_from_another_thread_always_ends_the_spin_quietly():
    """What rclpy's signal handler does: the context shut down under a spinning executor
    (a timer keeps it busy), at moments spread over its loop."""
    for i in range(SHUTDOWNS):
        context = new_context()
        node = rclpy.create_node('until_shutdown_test', context=context)
        node.create_timer(0.0, lambda: None)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        shutdown = threading.Timer(0.001 + 0.0002 * i, context.try_shutdown)
        shutdown.start()
        try:
            with until_shutdown(context):
                executor.spin()
        finally:
            shutdown.join()
            executor.shutdown()
            node.destroy_node()
        assert not context.ok()
