"""cosam_ros.sample_clock with a node in this process (tier 2): under use_sim_time the node
takes no /clock and its ROS time is that of the newest sample it took; use_sim_time false gives
the system clock, and setting it at run time switches between the two."""

import time

import pytest
import rclpy
from rclpy.parameter import Parameter

from cosam_ros import topics
from cosam_ros.sample_clock import SampleClock

pytestmark = pytest.mark.ros


def test_the_node_time_is_its_newest_sample_and_no_clock_is_taken(context):
    node = rclpy.create_node(
        'sampled', context=context, parameter_overrides=[Parameter('use_sim_time', value=True)]
    )
    try:
        assert node.get_subscriptions_info_by_topic(topics.CLOCK) != []  # rclpy's time source
        clock = SampleClock(node)
        assert node.get_subscriptions_info_by_topic(topics.CLOCK) == []
        assert node.get_clock().ros_time_is_active
        clock.advance(12_000_000_500)
        assert node.get_clock().now().nanoseconds == 12_000_000_500
        clock.advance(10_000_000_000)  # an older sample does not set the time back
        assert node.get_clock().now().nanoseconds == 12_000_000_500
        clock.advance(12_002_000_500)
        assert node.get_clock().now().nanoseconds == 12_002_000_500
        # use_sim_time false at run time: the system clock; true again: the samples' time.
        assert node.set_parameters([Parameter('use_sim_time', value=False)])[0].successful
        assert abs(node.get_clock().now().nanoseconds - time.time_ns()) < 10_000_000_000
        assert node.get_subscriptions_info_by_topic(topics.CLOCK) == []
        assert node.set_parameters([Parameter('use_sim_time', value=True)])[0].successful
        assert node.get_clock().now().nanoseconds == 12_002_000_500
        assert node.get_subscriptions_info_by_topic(topics.CLOCK) == []
    finally:
        node.destroy_node()


def test_without_sim_time_the_node_keeps_the_system_clock(context):
    node = rclpy.create_node('wall', context=context)
    try:
        clock = SampleClock(node)
        clock.advance(5_000_000)
        assert abs(node.get_clock().now().nanoseconds - time.time_ns()) < 10_000_000_000
    finally:
        node.destroy_node()
