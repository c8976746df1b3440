"""A single-threaded executor with a fast path for subscriptions: the per-sample executor cost of
the controller process.

rclpy's SingleThreadedExecutor rebuilds its wait set in Python at every wake-up: it gathers
every subscription, timer, service, client, guard condition and waitable of every node, checks
each one's callback group, enters each handle through an ExitStack and wraps each callback in a
task. With the four composed controller nodes that is about 30 services (six parameter services
and a type-description service a node) and the QoS event waitables, scanned four times a sample
to take four messages: measured here, about a quarter of the process's CPU.

`FastSubscriptionExecutor` waits on the subscriptions, timers, services and clients only, takes the
ready messages, runs the due timers and calls their callbacks directly, node by node, timers first
(rclpy's order). It gathers them once and again after every wake-up (rclpy wakes the executor on
every entity created or destroyed and every node added or removed), not at every wait: measured
with the four composed controller nodes (8 subscriptions, 28 services), 114 → 81 µs of CPU a wait
with nothing ready. The rest is served by rclpy's own executor, with subscriptions and timers left
out of its wait set, in a full scan: at once when a service request or a client's response is ready
(the fast path only sees that it is), when the executor is woken (`wake()`: a node added or
removed, an entity created, a task or a future done), and every `full_scan_period` [s, wall] for
the waitables (QoS events, action servers and clients) and the nodes' guard conditions, which the
fast path does not see. A full scan rebuilds rclpy's wait set of every entity in Python (measured:
about a millisecond with a node's dozen services and event handlers on the loaded 2-core machine),
so it runs only when something needs it. rclpy's own wake-up guard is left out of the fast path:
rclpy's executor triggers it after every callback it runs, which would make every full scan call
for another one. So a message, a timer, a service request or a response is served as with rclpy's
executor, a waitable or a node's guard condition up to `full_scan_period` later (more while a long
callback runs).

For one thread only: callbacks run in the thread that spins. Callback groups are not consulted on
the fast path. For plain callbacks that changes nothing (in one thread no callback runs while
another does), but an async callback (a coroutine) does not hold its group while it awaits: rclpy's
executor would not start another callback of a mutually exclusive group meanwhile, this one does.
An async callback runs to its first await at once and then on as a task of the full scan. Nodes
that rely on groups with coroutines should spin on rclpy's executor (COSAM_EXECUTOR=single); none
of this package's does.
"""

from collections.abc import Callable, Coroutine
import inspect
import time
from typing import Optional

from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    ConditionReachedException,
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
    TimeoutException,
    TimeoutObject,
)
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.task import Task
from rclpy.timer import Timer

FULL_SCAN_PERIOD = 0.1  # [s, wall] longest a waitable (QoS event, action) waits for the full scan


class FastSubscriptionExecutor(SingleThreadedExecutor):
    """See the module docstring. `full_scan_period`: [s, wall], > 0."""

    def __init__(
        self, *, context: Optional[Context] = None, full_scan_period: float = FULL_SCAN_PERIOD
    ):
        super().__init__(context=context)
        if not full_scan_period > 0.0:
            self.shutdown()
            raise ValueError(f'full_scan_period must be > 0 s, not {full_scan_period}')
        self._full_scan_period_ns = int(full_scan_period * 1e9)
        self._next_full_scan_ns = 0
        self._wait_set = None
        self._wait_set_size: tuple = ()
        # (timers and subscriptions, services, clients) of every node, gathered anew after a
        # wake-up (rclpy wakes the executor on every entity created or destroyed, on every node
        # added or removed).
        self._entities: Optional[tuple] = None
        self._generation = 0  # wake-ups so far: a gathering older than the last one is not kept
        self._wake_guard = GuardCondition(
            callback=None, callback_group=None, context=self._context
        )

    # -- wake-ups that call for a full scan ----------------------------------------------

    def wake(self) -> None:
        super().wake()
        self._wake_fast_path()

    def create_task(self, callback, *args, **kwargs) -> Task:
        if self._is_shutdown:
            raise ShutdownException('the executor is shut down')
        task = super().create_task(callback, *args, **kwargs)
        self._wake_fast_path()
        return task

    def add_node(self, node: Node) -> bool:
        added = super().add_node(node)
        self._wake_fast_path()
        return added

    def remove_node(self, node: Node) -> None:
        super().remove_node(node)
        self._wake_fast_path()

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        done = super().shutdown(timeout_sec)
        with self._shutdown_lock:
            if getattr(self, '_wake_guard', None) is not None:
                self._wake_guard.trigger()  # a spin waiting on the fast path returns now
                self._wake_guard.destroy()  # (deferred by rclpy while the wait holds it)
                self._wake_guard = None
        return done

    def _wake_fast_path(self) -> None:
        self._generation += 1
        self._entities = None
        with self._shutdown_lock:
            if getattr(self, '_wake_guard', None) is not None:
                self._wake_guard.trigger()

    # -- spinning ------------------------------------------------------------------------

    def can_execute(self, entity) -> bool:
        """rclpy's full scan leaves subscriptions and timers to the fast path."""
        return not isinstance(entity, (Subscription, Timer)) and super().can_execute(entity)

    def _spin_once_impl(
        self, timeout_sec=None, wait_condition: Callable[[], bool] = lambda: False
    ) -> None:
        """What spin_once and spin_once_until_future_complete (SingleThreadedExecutor's) call:
        handle the ready messages, or the work of a due full scan, waiting at most
        `timeout_sec` [s, wall, or rclpy's TimeoutObject; None or < 0: until there is some];
        return early once `wait_condition()` (the future is done)."""
        if isinstance(timeout_sec, TimeoutObject):
            timeout_sec = timeout_sec.timeout
        deadline = (
            None
            if timeout_sec is None or timeout_sec < 0
            else (time.monotonic_ns() + int(timeout_sec * 1e9))
        )
        while not self._is_shutdown and not wait_condition():
            now = time.monotonic_ns()
            if now >= self._next_full_scan_ns:
                self._next_full_scan_ns = now + self._full_scan_period_ns
                if self._full_scan(wait_condition):
                    return
                now = time.monotonic_ns()
            wait_ns = self._next_full_scan_ns - now
            if deadline is not None:
                wait_ns = min(wait_ns, deadline - now)
            if self._fast_path(max(wait_ns, 0)):
                return
            if deadline is not None and time.monotonic_ns() >= deadline:
                return

    def _full_scan(self, wait_condition: Callable[[], bool]) -> bool:
        """Run every callback rclpy's executor finds ready now (subscriptions and timers aside);
        True if it ran one."""
        ran = False
        while True:
            try:
                handler, _, _ = self.wait_for_ready_callbacks(0.0, None, wait_condition)
            except (TimeoutException, ShutdownException, ConditionReachedException):
                return ran
            handler()
            if handler.exception() is not None:
                raise handler.exception()
            ran = True

    def _fast_path(self, timeout_ns: int) -> bool:
        """Wait up to `timeout_ns` [ns] on the subscriptions and timers; take and handle the
        ready messages and run the due timers, node by node, timers first (rclpy's order).
        True if it handled work or the executor is shut down; a wake-up makes the next full
        scan due now."""
        guards = [self._wake_guard, self._sigint_gc]
        if None in guards:  # shut down meanwhile
            return True
        entered = []
        order, services, clients = self._entities or self._gather_entities()
        try:
            for guard in guards:
                if not _enter(guard.handle, entered):
                    return True  # destroyed by a shutdown from another thread
            # An entity destroyed meanwhile (its handle refuses to be entered) is left out.
            order = [e for e in order if _enter(e.handle, entered)]
            # Services and clients are only watched here: a ready one calls for the full scan,
            # which serves it.
            services = [s for s in services if _enter(s, entered)]
            clients = [c for c in clients if _enter(c, entered)]
            if not _enter(self._context.handle, entered):
                return True
            timers = sum(isinstance(e, Timer) for e in order)
            wait_set = self._wait_set_for(
                len(order) - timers, len(guards), timers, len(clients), len(services)
            )
            wait_set.clear_entities()
            for entity in order:
                if isinstance(entity, Timer):
                    wait_set.add_timer(entity.handle)
                else:
                    wait_set.add_subscription(entity.handle)
            for guard in guards:
                wait_set.add_guard_condition(guard.handle)
            for service in services:
                wait_set.add_service(service)
            for client in clients:
                wait_set.add_client(client)
            wait_set.wait(timeout_ns)
            if self._is_shutdown:
                return True
            if not self._context.ok():
                raise ExternalShutdownException()
            ready = set(wait_set.get_ready_entities('subscription'))
            ready.update(wait_set.get_ready_entities('timer'))
            if (
                wait_set.get_ready_entities('guard_condition')
                or (services and wait_set.get_ready_entities('service'))
                or (clients and wait_set.get_ready_entities('client'))
            ):
                self._next_full_scan_ns = 0
        finally:
            for handle in reversed(entered):
                handle.__exit__(None, None, None)
        handled = False
        for entity in order:
            if self._is_shutdown:  # shut down by a callback: the rest is not run
                return True
            if entity.handle.pointer not in ready:  # (0 once destroyed by a callback)
                continue
            if isinstance(entity, Timer):
                ran, pending = _call_timer(entity)
            else:
                ran, pending = _take_and_call(entity)
            handled = handled or ran
            if pending is not None:
                self._run_task(pending)
        return handled

    def _run_task(self, coroutine: Coroutine) -> None:
        """An async callback: run to its first wait now, as rclpy's executor does, then on as a
        task of the full scan; its exception propagates like a plain callback's."""
        task = Task(coroutine, executor=self)
        task()
        if task.exception() is not None:
            raise task.exception()
        if not task.done() and not self._is_shutdown:
            with self._tasks_lock:
                self._tasks.append((task, None, None))
            self._wake_fast_path()

    def _gather_entities(self) -> tuple:
        """(the timers and subscriptions node by node, timers first (rclpy's order), the
        service handles, the client handles) of every node; kept until the next wake-up."""
        generation = self._generation
        order, services, clients = [], [], []
        for node in self.get_nodes():
            order += node.timers
            order += node.subscriptions
            services += [s.handle for s in node.services]
            clients += [c.handle for c in node.clients]
        entities = (order, services, clients)
        if generation == self._generation:  # else woken meanwhile (another thread): gather again
            self._entities = entities
        return entities

    def _wait_set_for(
        self, subscriptions: int, guards: int, timers: int, clients: int, services: int
    ):
        """The wait set, made anew only when the number of entities changes."""
        size = (subscriptions, guards, timers, clients, services)
        if size != self._wait_set_size:
            self._wait_set = _rclpy.WaitSet(
                subscriptions, guards, timers, clients, services, 0, self._context.handle
            )
            self._wait_set_size = size
        return self._wait_set


def _enter(handle, entered: list) -> bool:
    """Enter a Destroyable `handle` (rclpy then defers its destruction) and list it; False if
    it is destroyed already."""
    try:
        handle.__enter__()
    except InvalidHandle:
        return False
    entered.append(handle)
    return True


def _call_timer(timer: Timer) -> tuple:
    """(ran, coroutine or None): start the timer's next period and call its callback, as
    rclpy's executor does, unless an earlier callback cancelled or destroyed it."""
    try:
        with timer.handle:
            if not timer.handle.is_timer_ready():  # a ROS-time jump woke it, or cancelled
                return False, None
            timer.handle.call_timer()
    except InvalidHandle:
        return False, None
    result = timer.callback()
    return True, (result if inspect.iscoroutine(result) else None)


def _take_and_call(subscription: Subscription) -> tuple:
    """(ran, coroutine or None): take one message of `subscription` and call its callback, as
    rclpy's executor does."""
    try:
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
    except InvalidHandle:
        return False, None
    if taken is None:
        return False, None
    if subscription._callback_type is Subscription.CallbackType.MessageOnly:
        result = subscription.callback(taken[0])
    else:
        result = subscription.callback(*taken)
    return True, (result if inspect.iscoroutine(result) else None)
