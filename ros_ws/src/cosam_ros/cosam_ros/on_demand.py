"""Subscriptions read where their messages are used, not by the executor.

A message the executor takes costs far more than most uses of it: measured with a bare node,
500 Hz of /clock alone took 85 % of a core on rclpy's multi-threaded executor, 32 % on the
single-threaded one, 14 % on FastSubscriptionExecutor (the planner's module docstring,
cosam_planner.planner_node, Load, has the figures and the planner's use). A node that needs
the 1/T0 streams only now and then (the planner to measure, the scene node a few dozen times a
second) puts their subscriptions in an `OnDemandGroup` (`on_demand_reader`), which the
executor never waits on nor runs, and takes what came with `take_all` where it needs it: a
message then costs its DDS delivery only.

Such subscriptions carry no QoS event handler (`NO_EVENTS`): one in the executor's wait set
wakes it at every message (rmw_fastrtps). rclpy's own /clock subscription (use_sim_time) is
moved into the group with `move_clock_subscriptions` and fed to the node's clock with
`refresh_clock` before simulated time is read. FastSubscriptionExecutor ignores callback
groups: a node with on-demand readers spins on rclpy's executors.
"""

import contextlib

from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node

from cosam_ros import topics

# For the subscriptions of an OnDemandGroup: no QoS event handler.
NO_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)


def unused(_message) -> None:
    """The callback of a reader in an OnDemandGroup, which the executor never calls."""


class OnDemandGroup(CallbackGroup):
    """A callback group the executor never waits on nor runs: its subscriptions are read where
    their messages are used (`take_all`), so a message costs its DDS delivery only."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def on_demand_reader(
    node: Node, group: OnDemandGroup, msg_type: type, topic: str, qos, raw: bool = False
):
    """A subscription of `node` to `topic` in `group`, without QoS event handlers, to be read
    with `take_all` (raw: the messages serialised)."""
    return node.create_subscription(
        msg_type, topic, unused, qos, callback_group=group, event_callbacks=NO_EVENTS, raw=raw
    )


def take_all(subscription) -> list:
    """The messages waiting in `subscription`'s history (serialised if it is raw), oldest first;
    none once it is destroyed (the node shutting down)."""
    messages = []
    with contextlib.suppress(InvalidHandle), subscription.handle:
        while (
            taken := subscription.handle.take_message(subscription.msg_type, subscription.raw)
        ) is not None:
            messages.append(taken[0])
    return messages


def move_clock_subscriptions(node: Node, group: OnDemandGroup) -> list:
    """rclpy's /clock subscription of `node` (use_sim_time), moved with its event handlers into
    `group` (also one that rclpy makes anew when use_sim_time is set again); returns them."""
    readers = [s for s in node.subscriptions if s.topic_name == topics.CLOCK]
    for reader in readers:
        if reader.callback_group is not group:
            for entity in (reader, *reader.event_handlers):
                entity.callback_group = group
                group.add_entity(entity)
    return readers


def refresh_clock(node: Node, group: OnDemandGroup) -> None:
    """Give `node`'s clock the newest /clock message (use_sim_time; else a no-op)."""
    for reader in move_clock_subscriptions(node, group):
        messages = take_all(reader)
        if messages:
            reader.callback(messages[-1])
