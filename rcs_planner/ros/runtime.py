"""Running the package's nodes: spin until SIGINT or SIGTERM, and a lifecycle service that cannot crash."""

from __future__ import annotations

import faulthandler
import signal
import sys
import time
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node

__all__ = ["guard_change_state", "run_node", "spin_until_shutdown"]


def run_node(make: Callable[[], Node], name: str, args: list[str] | None = None) -> None:
    """``rclpy.init``, build the node with ``make()``, spin it until SIGINT or SIGTERM, destroy it and
    shut down. A bad parameter at start-up ends the process with status 1 and the reason, without
    a traceback. SIGINT, like SIGTERM, only shuts the context down: Python's own handler would raise
    KeyboardInterrupt wherever the main thread is, even halfway through building an rclpy object,
    which then fails when it is collected and prints a traceback at exit.

    A process still running :data:`SHUTDOWN_DUMP_S` after the signal, or after it began to shut
    down, prints the stack of every thread to stderr and goes on: what a hang at exit was doing."""
    for signum in (signal.SIGINT, signal.SIGTERM):  # rclpy's handler, installed by init, chains to it
        signal.signal(signum, _on_stop_signal)
    rclpy.init(args=args)
    node = None
    failed = False
    try:
        try:
            node = make()
        except RuntimeError:  # SIGINT or SIGTERM while the node was being built
            if not _shut_down_within(SHUTDOWN_GRACE_S):
                raise
        if node is not None:
            spin_until_shutdown(node)
    except ParameterException as exc:  # bad parameter value at start-up: say which, without a traceback
        get_logger(name).fatal(f"invalid parameters: {exc}")
        failed = True
    finally:
        _dump_stacks_later()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if failed:
        raise SystemExit(1)


#: how long after SIGINT or SIGTERM, or after it began to shut down, a node process that is still
#: running prints every thread's stack to stderr, s
SHUTDOWN_DUMP_S = 10.0
#: how long an error in spin may wait for the context to read as shut down before it is raised
SHUTDOWN_GRACE_S = 1.0
#: the longest the executor waits in one go before it looks at the context again, s (steady time)
SPIN_PERIOD_S = 0.25


def spin_until_shutdown(node: Node, period_s: float = SPIN_PERIOD_S) -> None:
    """Spin ``node`` on a single-threaded executor until its context is shut down.

    rclpy's signal handler wakes the executor with a guard condition and then, from its own
    thread, shuts the context down. When the executor takes the wake-up before the shutdown, it
    finds the context still up and waits again, and nothing need wake it later: with a simulated
    clock that stands still, no timer fires, and under ``rclpy.spin`` an occasional SIGINT left such
    a node waiting for good. So each wait lasts at most ``period_s`` of steady time.
    """
    context = node.context
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        while context.ok():
            try:
                executor.spin_once(timeout_sec=period_s)
            except ExternalShutdownException:
                break
            except RuntimeError:
                # the signal handler's shutdown lands at any moment: a publish, a take or the next
                # wait set then raises RCLError (a RuntimeError), sometimes before the context reads
                # as shut down. That is the shutdown asked for, not a failure.
                if _shut_down_within(SHUTDOWN_GRACE_S, context):
                    break
                raise
    finally:
        executor.remove_node(node)
        executor.shutdown()


def _on_stop_signal(signum: int, frame: object) -> None:
    """The Python-level handler of SIGINT and SIGTERM: rclpy's own handler acts on the signal; this one
    only arms the stack dump of a process that then fails to exit (:func:`_dump_stacks_later`)."""
    _dump_stacks_later()


def _dump_stacks_later() -> None:
    """Print every thread's stack to stderr if the process still runs :data:`SHUTDOWN_DUMP_S` from now
    (a watchdog thread of :mod:`faulthandler`, which works while the main thread is stuck in C code)."""
    faulthandler.dump_traceback_later(SHUTDOWN_DUMP_S, file=sys.stderr)


def _shut_down_within(seconds: float, context: Context | None = None) -> bool:
    """Whether ``context`` (default: rclpy's) is shut down now or within ``seconds`` (polled every 10 ms)."""
    deadline = time.monotonic() + seconds
    while rclpy.ok(context=context):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


def guard_change_state(node: Node, warn: Callable[[str, str], None]) -> None:
    """rclpy's lifecycle ``change_state`` service raises (and ends the process) for a transition that
    the current state does not have: answer such a request with ``success: false`` and a warning."""
    service = getattr(node, "_service_change_state", None)
    if service is None:
        return
    original = service.callback

    def change_state(request, response):
        try:
            return original(request, response)
        except RuntimeError as exc:  # RCLError: the transition is not registered for this state
            warn("lifecycle", f"change_state: transition {request.transition.id} "
                              f"{request.transition.label!r} refused: {exc}")
            response.success = False
            return response

    service.callback = change_state
