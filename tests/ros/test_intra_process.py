"""cosam_ros.intra_process with nodes in this process (tier 2): local topics are delivered as
objects, and on DDS only while someone outside listens; an outside topic is subscribed once
and fanned out in order; misuse is refused; shared values are computed once per key."""

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from cosam_ros import topics
from cosam_ros.intra_process import IntraProcessBus, IntraProcessError
from rosutil import wait_for

pytestmark = pytest.mark.ros

LOCAL = '/test/local'
OUTSIDE = '/test/outside'


@pytest.fixture
def nodes(context):
    made = [rclpy.create_node(name, context=context) for name in ('first', 'second', 'other')]
    yield made
    for node in made:
        node.destroy_node()


def test_a_local_topic_is_delivered_as_the_object_itself_in_subscription_order(nodes):
    first, second, _ = nodes
    bus = IntraProcessBus([LOCAL])
    got = []
    bus.subscribe(second, String, LOCAL, lambda m: got.append(('a', m)), topics.INPUT_QOS)
    bus.subscribe(first, String, LOCAL, lambda m: got.append(('b', m)), topics.INPUT_QOS)
    publisher = bus.publisher(first, String, LOCAL, topics.COMMAND_QOS)
    bus.check()
    msg = String(data='sample 7')
    publisher.publish(msg)
    assert got == [('a', msg), ('b', msg)]
    assert got[0][1] is msg and got[1][1] is msg
    # No DDS subscription was made for a topic of the process.
    assert second.get_subscriptions_info_by_topic(LOCAL) == []
    assert publisher.get_subscription_count() == 2


def test_a_local_topic_goes_on_dds_only_while_another_process_listens(context, nodes):
    first, _, other = nodes
    bus = IntraProcessBus([LOCAL])
    publisher = bus.publisher(first, String, LOCAL, topics.COMMAND_QOS)
    sent = []
    publisher.publisher.publish = sent.append  # what would go on DDS
    publisher.publish(String(data='nobody outside'))
    assert sent == []
    outside = []
    other.create_subscription(String, LOCAL, outside.append, topics.INPUT_QOS)
    assert wait_for(lambda: publisher.publisher.get_subscription_count() == 1, 10.0)
    publisher.publish(String(data='a recorder listens'))
    assert [m.data for m in sent] == ['a recorder listens']


def test_a_value_goes_to_the_process_and_its_message_is_made_only_for_dds(context, nodes):
    first, second, other = nodes
    bus = IntraProcessBus([LOCAL])
    got = []
    bus.subscribe(second, String, LOCAL, got.append, topics.INPUT_QOS)
    publisher = bus.publisher(first, String, LOCAL, topics.COMMAND_QOS)
    sent, made = [], []
    publisher.publisher.publish = sent.append  # what would go on DDS

    def message(text):
        made.append(text)
        return String(data=text)

    value = {'sample': 7}
    publisher.publish_value(value, lambda: message('nobody outside'))
    assert got == [value] and got[0] is value  # the value itself, no message
    assert made == [] and sent == []
    other.create_subscription(String, LOCAL, lambda m: None, topics.INPUT_QOS)
    assert wait_for(lambda: publisher.publisher.get_subscription_count() == 1, 10.0)
    publisher.publish_value({'sample': 8}, lambda: message('a recorder listens'))
    assert [m.data for m in sent] == ['a recorder listens'] and len(got) == 2


def test_an_outside_topic_is_subscribed_once_and_fanned_out_deserialised_once(context, nodes):
    first, second, other = nodes
    bus = IntraProcessBus([LOCAL])
    got = []
    bus.subscribe(first, String, OUTSIDE, lambda m: got.append(('first', m)), topics.INPUT_QOS)
    bus.subscribe(second, String, OUTSIDE, lambda m: got.append(('second', m)), topics.INPUT_QOS)
    assert len(first.get_subscriptions_info_by_topic(OUTSIDE)) == 1
    publisher = other.create_publisher(String, OUTSIDE, topics.SENSOR_QOS)
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    try:
        assert wait_for(lambda: publisher.get_subscription_count() == 1, 10.0)
        publisher.publish(String(data='joint states of k'))
        assert wait_for(lambda: (executor.spin_once(timeout_sec=0.05), len(got) == 2)[1], 10.0)
    finally:
        executor.shutdown()
    assert [who for who, _ in got] == ['first', 'second']
    assert got[0][1] is got[1][1]  # one object: deserialised once
    assert got[0][1].data == 'joint states of k'


def test_the_dds_copy_of_a_local_topic_follows_the_delivery_that_made_it(context, nodes):
    """Published while an outside message is being delivered (a sample in progress), the DDS
    copy of a local topic goes out once every subscriber of that message has run: after
    what the last one publishes (the command), in the order the copies were made."""
    first, second, other = nodes
    bus = IntraProcessBus([LOCAL])
    local = bus.publisher(first, String, LOCAL, topics.COMMAND_QOS)
    command = first.create_publisher(String, '/test/command', topics.COMMAND_QOS)
    order = []
    local.publisher.publish = lambda m: order.append(('dds', m.data))
    command.publish = lambda m: order.append(('command', m.data))
    other.create_subscription(String, LOCAL, lambda m: None, topics.INPUT_QOS)
    assert wait_for(lambda: local.publisher.get_subscription_count() == 1, 10.0)
    bus.subscribe(first, String, LOCAL, lambda v: order.append(('local', v)), topics.INPUT_QOS)

    def first_block(msg):
        local.publish_value('forces', lambda: String(data='forces'))
        bus.after_delivery(lambda: order.append(('estimate', msg.data)))

    bus.subscribe(first, String, OUTSIDE, first_block, topics.INPUT_QOS)
    bus.subscribe(
        second, String, OUTSIDE, lambda m: command.publish(String(data=m.data)), topics.INPUT_QOS
    )
    deliver = bus._subscriptions[OUTSIDE].callback
    deliver(String(data='k'))
    assert order == [('local', 'forces'), ('command', 'k'), ('dds', 'forces'), ('estimate', 'k')]
    # flush: the waiting copies go now (after the command, before what follows: the status).
    order.clear()
    bus._subscribers[OUTSIDE][-1] = lambda m: (
        command.publish(String(data=m.data)),
        bus.flush(),
        order.append(('status', m.data)),
    )
    deliver(String(data='k+1'))
    assert order == [
        ('local', 'forces'),
        ('command', 'k+1'),
        ('dds', 'forces'),
        ('estimate', 'k+1'),
        ('status', 'k+1'),
    ]
    order.clear()
    bus.after_delivery(lambda: order.append(('at once', None)))  # no delivery under way
    assert order == [('at once', None)]


def test_misuse_is_refused(nodes):
    first, second, _ = nodes
    bus = IntraProcessBus([LOCAL, '/test/never_published'])
    bus.publisher(first, String, LOCAL, topics.COMMAND_QOS)
    with pytest.raises(IntraProcessError, match='has a publisher in this process already'):
        bus.publisher(second, String, LOCAL, topics.COMMAND_QOS)
    with pytest.raises(IntraProcessError, match='/test/never_published'):
        bus.check()
    bus.subscribe(first, String, OUTSIDE, lambda m: None, topics.INPUT_QOS)
    with pytest.raises(IntraProcessError, match='subscribed in this process as'):
        bus.subscribe(second, String, OUTSIDE, lambda m: None, topics.SENSOR_QOS)


def test_a_shared_value_is_computed_once_per_key_and_a_failure_is_not_kept():
    bus = IntraProcessBus([])
    calls = []
    inputs = (object(), object())

    def compute():
        calls.append(1)
        return len(calls)

    key = ('grasp', *map(id, inputs))
    assert bus.shared(key, inputs, compute) == 1
    assert bus.shared(key, inputs, compute) == 1  # the other nodes of the process
    assert bus.shared(('grasp', 0, 0), (), compute) == 2

    def fail():
        raise ValueError('bad measurement')

    for _ in range(2):  # every node gets the error
        with pytest.raises(ValueError, match='bad measurement'):
            bus.shared(('bad',), (), fail)
    assert bus.shared(('grasp', 0, 0), (), compute) == 2
