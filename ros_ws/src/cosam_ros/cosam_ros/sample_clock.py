"""The ROS time of a node that works on control samples: its newest sample's time, not /clock.

A controller node stamps every output with the time of its sample, t_k = k·T0 (eq. (11)), and
reads no other time. Under `use_sim_time` rclpy would subscribe it to /clock: one more message a
sample taken, deserialised and handled by every controller process, for a time nothing in it
reads. A `SampleClock` drops that subscription and sets the node's ROS time to t_k when the node
takes sample k, which is what /clock said when the simulator published that sample (its log
lines, parameter events and any `now()` in it read simulated time as before). With
`use_sim_time` false the node's clock is the system clock, as with rclpy's time source, and
setting the parameter at run time switches between the two.
"""

from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.time import Time


class SampleClock:
    """Drives `node`'s ROS time from the samples it takes (see the module docstring)."""

    def __init__(self, node: Node):
        node._time_source.detach_node()  # drops its /clock subscription (no public accessor)
        self._clock = node.get_clock()
        self._newest_ns = -1

    def advance(self, stamp_ns: int) -> None:
        """The node took the sample of time `stamp_ns` [ns]: its ROS time, if newer."""
        if stamp_ns > self._newest_ns:
            self._newest_ns = stamp_ns
            self._clock.set_ros_time_override(
                Time(nanoseconds=stamp_ns, clock_type=ClockType.ROS_TIME)
            )
