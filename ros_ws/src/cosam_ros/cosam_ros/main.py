"""main() of every CoSAM² node: the Jazzy spin pattern.

The executor is the single-threaded one. COSAM_EXECUTOR=events selects rclpy's experimental
EventsExecutor (less latency and CPU per hop), which is for benchmarks only: with it the
simulator's lockstep timer and its service stopped being served here (rclpy 7.1.6).
"""

from collections.abc import Callable, Iterator
import contextlib
import os
from typing import Optional

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from cosam_core.exceptions import CosamError
from cosam_ros.parameters import ParameterError

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # an rclpy without it: the single-threaded executor does the same job
    EventsExecutor = SingleThreadedExecutor


@contextlib.contextmanager
def until_shutdown(context: Optional[Context] = None) -> Iterator[None]:
    """Run the block (a spin) until Ctrl-C or SIGTERM, and end it quietly then.

    rclpy's signal handler shuts the context down from another thread. When that lands
    between the executor's ok() check and its building of the wait set, rclpy raises
    RCLError (a RuntimeError, "the given context is not valid") instead of
    ExternalShutdownException (ros2/ros2cli#854; measured here: up to 9 in 300 shutdowns of
    a busy executor on a loaded CPU). A RuntimeError while the context is no longer ok is that
    same shutdown; any other RuntimeError propagates.
    """
    try:
        yield
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if (context or rclpy.get_default_context()).ok():
            raise


def run(node_factory: Callable[[], Node], name: str, args=None) -> None:
    """Create the node, spin it until Ctrl-C or shutdown; a bad parameter exits with code 2."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        use_events = os.environ.get('COSAM_EXECUTOR', 'single') == 'events'
        executor = EventsExecutor() if use_events else SingleThreadedExecutor()
        executor.add_node(node)
        with until_shutdown():
            executor.spin()
    except (ParameterError, CosamError) as error:
        print(f'[{name}] cannot start: {error}', flush=True)
        raise SystemExit(2) from error
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
