"""cosam_ros.executors.FastSubscriptionExecutor (tier 2, private contexts): it serves what
rclpy's single-threaded executor serves (messages in order, services, timers, futures, nodes
added while spinning, shutdown), and the fast path is what takes the messages."""

import threading

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_msgs.msg import Int32
from std_srvs.srv import Trigger

from cosam_ros import executors
from cosam_ros.executors import FastSubscriptionExecutor
from rosutil import wait_for

pytestmark = pytest.mark.ros

HANG_GUARD = 20.0  # [s] wall, only against a hang
MESSAGES = 50
RELIABLE = QoSProfile(depth=MESSAGES, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def spun(context):
    """(executor, nodes list): a FastSubscriptionExecutor spinning in a thread; every node
    appended to the list is destroyed at the end."""
    executor = FastSubscriptionExecutor(context=context)
    nodes = []
    thread = threading.Thread(target=executor.spin, daemon=True)
    yield executor, nodes, thread
    executor.shutdown()
    if thread.ident is not None:
        thread.join(HANG_GUARD)
        assert not thread.is_alive()
    for node in nodes:
        node.destroy_node()


@pytest.fixture
def fast(context, request):
    """(executor, node): a FastSubscriptionExecutor and a node named after the test, not yet
    added to it; both shut down at the end."""
    executor = FastSubscriptionExecutor(context=context)
    node = rclpy.create_node(request.node.originalname, context=context)
    yield executor, node
    executor.shutdown()
    node.destroy_node()


def spin_until(executor, predicate) -> bool:
    return wait_for(
        lambda: (executor.spin_once(timeout_sec=0.01), predicate())[1], HANG_GUARD, step=0.0
    )


def test_messages_come_in_order_through_the_fast_path(fast, monkeypatch):
    executor, node = fast
    taken = []
    real_take = executors._take_and_call
    monkeypatch.setattr(
        executors, '_take_and_call', lambda s: taken.append(s.topic_name) or real_take(s)
    )
    received, with_info = [], []
    node.create_subscription(Int32, 'numbers', lambda m: received.append(m.data), RELIABLE)
    node.create_subscription(
        Int32,
        'numbers',
        lambda m, info: with_info.append((m.data, info['source_timestamp'])),
        RELIABLE,
    )
    publisher = node.create_publisher(Int32, 'numbers', RELIABLE)
    executor.add_node(node)
    assert wait_for(lambda: publisher.get_subscription_count() == 2, HANG_GUARD)
    for i in range(MESSAGES):
        publisher.publish(Int32(data=i))
    assert spin_until(executor, lambda: len(received) == len(with_info) == MESSAGES)
    assert received == list(range(MESSAGES))
    assert [d for d, _ in with_info] == list(range(MESSAGES))
    assert all(stamp > 0 for _, stamp in with_info)  # the (msg, info) callback form
    assert taken.count('/numbers') >= MESSAGES  # not rclpy's full scan


def test_a_service_is_answered_while_the_fast_path_is_never_idle(context, spun):
    executor, nodes, thread = spun
    server = rclpy.create_node('fast_server', context=context)
    nodes.append(server)
    server.create_timer(0.0, lambda: None)  # always due: the fast path always has work
    server.create_service(
        Trigger,
        'ping',
        lambda request, response: (
            setattr(response, 'success', True) or setattr(response, 'message', 'pong') or response
        ),
    )
    executor.add_node(server)
    thread.start()
    client_node = rclpy.create_node('fast_client', context=context)
    nodes.append(client_node)
    client = client_node.create_client(Trigger, 'ping')
    client_executor = SingleThreadedExecutor(context=context)
    client_executor.add_node(client_node)
    try:
        assert client.wait_for_service(timeout_sec=HANG_GUARD)
        future = client.call_async(Trigger.Request())
        client_executor.spin_until_future_complete(future, timeout_sec=HANG_GUARD)
        assert future.done() and future.result().success and future.result().message == 'pong'
    finally:
        client_executor.shutdown()


def test_a_request_and_its_response_are_served_without_waiting_for_the_periodic_scan(context):
    # With the periodic full scan an hour away, only the fast path's wake-ups on a ready
    # request (server) and a ready response (client) can serve the call.
    hour = 3600.0
    server = rclpy.create_node('fast_server_no_scan', context=context)
    client_node = rclpy.create_node('fast_client_no_scan', context=context)
    server_executor = FastSubscriptionExecutor(context=context, full_scan_period=hour)
    client_executor = FastSubscriptionExecutor(context=context, full_scan_period=hour)
    thread = threading.Thread(target=server_executor.spin, daemon=True)
    try:
        server.create_service(
            Trigger,
            'ping_no_scan',
            lambda request, response: setattr(response, 'success', True) or response,
        )
        client = client_node.create_client(Trigger, 'ping_no_scan')
        server_executor.add_node(server)
        client_executor.add_node(client_node)
        server_executor.spin_once(timeout_sec=0.0)  # the first (due) full scan
        client_executor.spin_once(timeout_sec=0.0)
        thread.start()
        assert client.wait_for_service(timeout_sec=HANG_GUARD)
        for _ in range(3):
            future = client.call_async(Trigger.Request())
            client_executor.spin_until_future_complete(future, timeout_sec=HANG_GUARD)
            assert future.done() and future.result().success
    finally:
        server_executor.shutdown()
        client_executor.shutdown()
        if thread.ident is not None:
            thread.join(HANG_GUARD)
        server.destroy_node()
        client_node.destroy_node()


def test_a_timer_fires_and_a_future_completes(fast, monkeypatch):
    executor, node = fast
    called = []
    real_call = executors._call_timer
    monkeypatch.setattr(executors, '_call_timer', lambda t: called.append(t) or real_call(t))
    ticks = []
    future = Future(executor=executor)

    def tick():
        ticks.append(1)
        if len(ticks) == 3:
            future.set_result('three')

    node.create_timer(0.01, tick)
    executor.add_node(node)
    executor.spin_until_future_complete(future, timeout_sec=HANG_GUARD)
    assert future.result() == 'three' and len(ticks) >= 3
    assert len(called) == len(ticks)  # on the fast path, not rclpy's full scan


def test_a_node_added_while_spinning_is_served(context, spun):
    executor, nodes, thread = spun
    thread.start()
    late = rclpy.create_node('fast_late', context=context)
    nodes.append(late)
    received = []
    late.create_subscription(Int32, 'late', lambda m: received.append(m.data), RELIABLE)
    executor.add_node(late)
    publisher = late.create_publisher(Int32, 'late', RELIABLE)
    assert wait_for(lambda: publisher.get_subscription_count() == 1, HANG_GUARD)
    publisher.publish(Int32(data=7))
    assert wait_for(lambda: received == [7], HANG_GUARD)


def test_entities_created_and_destroyed_while_spinning_are_seen(fast):
    """The fast path keeps its entities between wake-ups: one made or destroyed after the
    first spin is served, or no longer waited on, from the next wake-up."""
    executor, node = fast
    executor.add_node(node)
    publisher = node.create_publisher(Int32, 'made_late', RELIABLE)
    executor.spin_once(timeout_sec=0.0)  # the entities are gathered without the subscription
    received = []
    subscription = node.create_subscription(
        Int32, 'made_late', lambda m: received.append(m.data), RELIABLE
    )
    assert wait_for(lambda: publisher.get_subscription_count() == 1, HANG_GUARD)
    publisher.publish(Int32(data=3))
    assert spin_until(executor, lambda: received == [3])
    node.destroy_subscription(subscription)
    publisher.publish(Int32(data=4))
    for _ in range(5):
        executor.spin_once(timeout_sec=0.01)
    assert received == [3]
    assert executor._entities is not None and subscription not in executor._entities[0]


def test_spin_ends_on_executor_or_context_shutdown(context):
    node = rclpy.create_node('fast_shutdown', context=context)
    try:
        executor = FastSubscriptionExecutor(context=context)
        executor.add_node(node)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        executor.shutdown()
        thread.join(HANG_GUARD)
        assert not thread.is_alive()
        executor.spin_once(timeout_sec=0.01)  # after shutdown: returns, raises nothing

        executor = FastSubscriptionExecutor(context=context)
        executor.add_node(node)
        ended = []

        def spin():
            try:
                executor.spin()
            except rclpy.executors.ExternalShutdownException:
                ended.append('external shutdown')
            else:
                ended.append('returned')

        thread = threading.Thread(target=spin, daemon=True)
        thread.start()
        context.try_shutdown()
        thread.join(HANG_GUARD)
        assert not thread.is_alive() and ended
        executor.shutdown()
    finally:
        node.destroy_node()


def test_spin_once_returns_at_its_timeout_without_work(fast):
    executor, node = fast
    executor.add_node(node)
    for _ in range(3):
        executor.spin_once(timeout_sec=0.0)
        executor.spin_once(timeout_sec=0.002)


@pytest.mark.parametrize('period', [0.0, -1.0, float('nan')])
def test_a_bad_full_scan_period_is_refused(context, period):
    with pytest.raises(ValueError, match='full_scan_period'):
        FastSubscriptionExecutor(context=context, full_scan_period=period)


def test_an_async_callback_runs_to_its_end(fast):
    executor, node = fast
    done = []

    async def callback(msg):
        done.append(msg.data)

    node.create_subscription(Int32, 'async', callback, RELIABLE)
    publisher = node.create_publisher(Int32, 'async', RELIABLE)
    executor.add_node(node)
    assert wait_for(lambda: publisher.get_subscription_count() == 1, HANG_GUARD)
    publisher.publish(Int32(data=3))
    assert spin_until(executor, lambda: done == [3])


def test_an_async_timer_callback_runs_to_its_end(fast):
    executor, node = fast
    done = []

    async def callback():
        done.append(1)

    node.create_timer(0.001, callback)
    executor.add_node(node)
    assert spin_until(executor, lambda: len(done) >= 2)


@pytest.mark.parametrize('how', ['cancel', 'destroy'])
def test_a_timer_stopped_by_an_earlier_callback_of_the_same_wake_up_is_skipped(fast, how):
    """Both timers due in one wake-up; the first one's callback cancels or destroys the
    second (rclpy's executor skips it; this one once raised RCLError / InvalidHandle)."""
    executor, node = fast
    fired = []
    second = None

    def first():
        fired.append('first')
        if second is not None and second in node.timers:
            second.cancel() if how == 'cancel' else node.destroy_timer(second)

    node.create_timer(0.001, first)
    second = node.create_timer(0.001, lambda: fired.append('second'))
    executor.add_node(node)
    assert spin_until(executor, lambda: fired.count('first') >= 3)
    assert 'second' not in fired


def test_async_callbacks_run_in_the_order_of_their_subscriptions(fast):
    executor, node = fast
    order = []

    def make(label):
        async def callback(msg):
            order.append(f'{label}{msg.data}')

        return callback

    for label in 'ABC':
        node.create_subscription(Int32, 'ordered', make(label), RELIABLE)
    publisher = node.create_publisher(Int32, 'ordered', RELIABLE)
    executor.add_node(node)
    assert wait_for(lambda: publisher.get_subscription_count() == 3, HANG_GUARD)
    publisher.publish(Int32(data=0))
    publisher.publish(Int32(data=1))
    assert spin_until(executor, lambda: len(order) == 6)
    assert order == ['A0', 'B0', 'C0', 'A1', 'B1', 'C1']


def test_a_shutdown_inside_a_callback_ends_the_wake_up_quietly(fast):
    """The first of three callbacks of one message shuts the executor down: no exception,
    and the rest of the wake-up is not run (as with rclpy's executor)."""
    executor, node = fast
    ran = []

    def stop(msg):
        ran.append('stop')
        executor.shutdown()

    async def later(msg):
        ran.append('later')

    node.create_subscription(Int32, 'stop', stop, RELIABLE)
    node.create_subscription(Int32, 'stop', later, RELIABLE)
    node.create_subscription(Int32, 'stop', lambda m: ran.append('last'), RELIABLE)
    publisher = node.create_publisher(Int32, 'stop', RELIABLE)
    executor.add_node(node)
    assert wait_for(lambda: publisher.get_subscription_count() == 3, HANG_GUARD)
    publisher.publish(Int32(data=1))
    assert wait_for(
        lambda: (executor.spin_once(timeout_sec=0.01), bool(ran))[1], HANG_GUARD, step=0.0
    )
    assert ran == ['stop']
    executor.spin()  # shut down: returns at once
