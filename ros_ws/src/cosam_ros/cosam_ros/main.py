"""main() of every CoSAM² node: the Jazzy spin pattern.

The executor is the single-threaded one. COSAM_EXECUTOR=events selects rclpy's experimental
EventsExecutor (less latency and CPU per hop), which is for benchmarks only: with it the
simulator's lockstep timer and its service stopped being served here (rclpy 7.1.6).
"""

from collections.abc import Callable
import os

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from cosam_core.exceptions import CosamError
from cosam_ros.parameters import ParameterError

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # an rclpy without it: the single-threaded executor does the same job
    EventsExecutor = SingleThreadedExecutor


def run(node_factory: Callable[[], Node], name: str, args=None) -> None:
    """Create the node, spin it until Ctrl-C or shutdown; a bad parameter exits with code 2."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        use_events = os.environ.get('COSAM_EXECUTOR', 'single') == 'events'
        executor = EventsExecutor() if use_events else SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, CosamError) as error:
        print(f'[{name}] cannot start: {error}', flush=True)
        raise SystemExit(2) from error
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
