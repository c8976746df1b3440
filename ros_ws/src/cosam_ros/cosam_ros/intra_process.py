"""Intra-process communication for rclpy: nodes of one process hand messages to each other as
Python objects, the way rclcpp's intra-process manager does for composed components.

rclpy has no intra-process path: two nodes of one process still serialise, pass through DDS
and deserialise every message. An `IntraProcessBus` shared by the nodes of one process
(`cosam_controller.composed`) removes that for the topics it carries:

- a topic published in the process (`local_topics`) is delivered to the process's
  subscribers by a direct call at publish time, and published on DDS as well, but only while
  some other process subscribes to it (a recorder, a monitor); `publish_value` hands the
  subscribers in the process a plain value instead (numpy arrays, no message objects) and
  makes the message only for DDS, only while someone outside listens;
- a topic from outside the process is subscribed once for the whole process and each message,
  deserialised once, is handed to every subscriber in the process, in the order they
  subscribed;
- `shared(key, refs, compute)` lets the nodes compute a value of the same inputs once (the
  measured grasp of sample k).

QoS within the process is not applied: local delivery is immediate and lossless (reliable,
unbounded); the QoS given is the one the DDS endpoints use. A local topic is delivered in the
process before it goes on DDS, and a message on it from another process is not received (the
process is its one publisher). Its DDS copy goes out after the sample's command, which in lockstep
is what the simulator waits for: when compliant motion control has published the command (`flush`),
before its status, or else once the outside message that started the sample has reached every node
(`after_delivery`). A recording shows the command of k before the grasp forces of k, and the status
of k after both. Callbacks run in the caller's thread: use one single-threaded executor for the
process.
"""

from collections.abc import Callable, Iterable
from typing import Any, Optional

from rclpy.node import Node
from rclpy.qos import QoSProfile

from cosam_ros.events import publisher_events, subscription_events


class IntraProcessError(Exception):
    """A bus used against its rules (a local topic without a publisher, two publishers)."""


class IntraProcessPublisher:
    """Publishes to the subscribers in the process and, when others listen, on DDS (after the
    delivery under way: `IntraProcessBus.after_delivery`)."""

    def __init__(self, publisher, subscribers: list, after_delivery: Callable):
        self.publisher = publisher  # the rclpy publisher of the topic
        self._subscribers = subscribers  # callbacks in the process, shared with the bus
        self._after_delivery = after_delivery

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def publish(self, msg: Any) -> None:
        # Count first: a subscriber in the process may publish in turn (dataflow order).
        remote = self.publisher.get_subscription_count() > 0
        for callback in self._subscribers:
            callback(msg)
        if remote:
            self._after_delivery(lambda: self.publisher.publish(msg))

    def publish_value(self, value: Any, message: Callable[[], Any]) -> None:
        """Hand `value` to the subscribers in the process and, while another process
        subscribes, publish `message()` (the same content as a message) on DDS: the message is
        made only then. The subscribers of a local topic then take such values."""
        remote = self.publisher.get_subscription_count() > 0
        for callback in self._subscribers:
            callback(value)
        if remote:
            self._after_delivery(lambda: self.publisher.publish(message()))

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count() + len(self._subscribers)


class IntraProcessBus:
    """Topics between the nodes of one process (see the module docstring).

    local_topics: the topics some node of the process publishes; each needs exactly one
    publisher, created with `publisher()` before `check()`.
    """

    def __init__(self, local_topics: Iterable[str]):
        self.local_topics = frozenset(local_topics)
        self._subscribers: dict = {}  # topic -> [callback]
        self._publishers: dict = {}  # topic -> IntraProcessPublisher
        self._subscriptions: dict = {}  # topic -> rclpy subscription of an outside topic
        self._endpoints: dict = {}  # topic -> (message type, QoS) subscribed with
        self._shared_key: Optional[tuple] = None
        self._shared_refs: tuple = ()
        self._shared_value: Any = None
        self._delivering = 0  # deliveries of outside messages under way (nested: > 1)
        self._after: list = []  # calls waiting for the end of the delivery

    def publisher(self, node: Node, msg_type: type, topic: str, qos: QoSProfile):
        """A publisher of `topic` for `node`: intra-process for local topics, else rclpy's."""
        publisher = node.create_publisher(
            msg_type, topic, qos, event_callbacks=publisher_events(node, topic)
        )
        if topic not in self.local_topics:
            return publisher
        if topic in self._publishers:
            raise IntraProcessError(f'{topic} has a publisher in this process already')
        self._publishers[topic] = IntraProcessPublisher(
            publisher, self._subscribers.setdefault(topic, []), self.after_delivery
        )
        return self._publishers[topic]

    def subscribe(
        self,
        node: Node,
        msg_type: type,
        topic: str,
        callback: Callable,
        qos: QoSProfile,
        reader: Optional[Callable[[bytes], Any]] = None,
    ) -> None:
        """Call `callback(msg)` for every message on `topic`, deserialised once per process;
        with a `reader`, the subscription is raw and `callback` gets `reader(cdr_bytes)`,
        read once per process. IntraProcessError if another node subscribed to it with
        another type, QoS or kind of reading."""
        previous = self._endpoints.setdefault(topic, (msg_type, qos, reader is None))
        if previous != (msg_type, qos, reader is None):
            raise IntraProcessError(
                f'{topic} is subscribed in this process as {previous[0]} '
                f'with {previous[1]}; not as {msg_type} with {qos}'
            )
        self._subscribers.setdefault(topic, []).append(callback)
        if topic in self.local_topics or topic in self._subscriptions:
            return
        subscribers = self._subscribers[topic]

        def deliver(msg: Any) -> None:
            if reader is not None:
                msg = reader(msg)
            self._delivering += 1
            try:
                for each in subscribers:
                    each(msg)
            finally:
                self._delivering -= 1
                if not self._delivering:
                    self.flush()

        self._subscriptions[topic] = node.create_subscription(
            msg_type,
            topic,
            deliver,
            qos,
            event_callbacks=subscription_events(node, topic),
            raw=reader is not None,
        )

    def after_delivery(self, call: Callable[[], None]) -> None:
        """`call()` once the delivery of the outside message under way has reached every
        subscriber in the process (at once if none is under way). The process's DDS output that
        no node of the sample waits for goes there, so that it follows the sample's command
        (what the simulator waits for in lockstep) instead of preceding it."""
        if self._delivering:
            self._after.append(call)
        else:
            call()

    def flush(self) -> None:
        """Run the calls waiting for the end of the delivery, in order (the first exception is
        raised after the others ran): at its end, or sooner once the sample's command is out,
        so that what follows the command (the status) also follows them."""
        calls, self._after = self._after, []
        failure = None
        for call in calls:
            try:
                call()
            except Exception as error:  # noqa: BLE001 (raised below, after the others)
                failure = failure or error
        if failure is not None:
            raise failure

    def check(self) -> None:
        """IntraProcessError unless every local topic got its publisher."""
        missing = sorted(self.local_topics - set(self._publishers))
        if missing:
            raise IntraProcessError(f'no publisher in this process for {", ".join(missing)}')

    def shared(self, key: tuple, refs: tuple, compute: Callable[[], Any]) -> Any:
        """`compute()`, or its value for the same `key` if the last call had that key.

        key: what the value depends on, compared with ==; refs: objects the key names by
        id(), kept alive with the value so that their ids cannot be reused meanwhile.
        An exception of `compute` propagates and nothing is kept.
        """
        if key != self._shared_key:
            value = compute()
            self._shared_key, self._shared_refs, self._shared_value = key, refs, value
        return self._shared_value
