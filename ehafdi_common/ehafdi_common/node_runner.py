"""main() of every node executable: build the node, spin until Ctrl-C or shutdown, clean up."""

from __future__ import annotations

import ctypes
import faulthandler
import os
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor

from ehafdi_common.parameters import answer_malformed_parameter_requests

# An idle executor returns this often to look at the context; a shutdown wakes it at once anyway.
SPIN_PERIOD_S = 1.0
CALLBACK_ERROR_LOG_S = 5.0      # a callback that keeps failing is logged at most this often
CLEAN_UP_TIMEOUT_S = 5.0        # a stop not over by then ends the process: status 1, stacks on stderr
_PR_SET_PDEATHSIG = 1
# The process that started this one, read when a node module imports this one: before the slow
# imports (torch, numba) and the model, during which the parent may already have died.
_PARENT_PID = os.getppid()


def spin(make_node, args=None) -> int:
    """Build the node, spin it on an EventsExecutor, clean up; 1 (with the reason logged) if it
    cannot start.

    A signal may arrive at any moment: while the node is being built, while a callback runs (its
    publish then fails on the context the signal shut down), or during the clean-up itself (a
    second Ctrl-C: a terminal and `ros2 launch` both send one). Each is a normal stop, and the
    clean-up always runs to its end, because a process that leaves DDS half torn down can hang at
    exit: once it begins, Ctrl-C is ignored (SIGTERM and the watchdog still end a clean-up that hangs).
    """
    dump_stacks_on_request()
    rclpy.init(args=args)
    stop_with_parent()
    node = executor = None
    code = 0
    try:
        node = make_node()
        answer_malformed_parameter_requests(node)
        executor = EventsExecutor(context=node.context)
        executor.add_node(node)
        _spin(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:  # noqa: BLE001 - e.g. a missing model file: say why, exit non-zero
        if rclpy.ok():
            if node is not None:
                raise
            rclpy.logging.get_logger("ehafdi").error(f"cannot start: {error}")
            code = 1
        # else: the context was shut down under us by a signal, a normal stop
    finally:
        # first: a Ctrl-C raised anywhere in the clean-up, even in clean_up_done() after rclpy's
        # shutdown gave SIGINT back to Python, killed nodes under ros2 launch with status -2
        _ignore_further_interrupts()
        end_if_clean_up_hangs()
        _clean_up(node, executor)
        clean_up_done()
    return code


def dump_stacks_on_request() -> None:
    """SIGUSR1 writes every thread's stack to stderr, the process going on: what a node that does
    not answer is doing. faulthandler's handler is C, so it answers a main thread stuck in C too."""
    if hasattr(signal, "SIGUSR1"):
        faulthandler.register(signal.SIGUSR1, all_threads=True, chain=False)


def end_if_clean_up_hangs(timeout_s: float = CLEAN_UP_TIMEOUT_S) -> None:
    """End the process with status 1, every thread's stack on stderr, unless clean_up_done() comes
    within timeout_s. Fast DDS 2.14 can deadlock while it deletes a participant: set_listener spins,
    holding its lock and Python's GIL, for a discovery callback that waits on that lock, and the
    process would burn a core for ever. faulthandler's watchdog is a C thread: it needs no GIL."""
    faulthandler.dump_traceback_later(timeout_s, exit=True)


def clean_up_done() -> None:
    faulthandler.cancel_dump_traceback_later()


def _spin(node, executor) -> None:
    """Until shutdown. spin_once in a loop, because this executor's spin() busy-waits on a core and
    misses SIGINT (rclpy 7.1). An exception out of a callback (the nodes catch their own; rclpy's
    services may raise on a malformed request) is logged and the node goes on."""
    logger = node.get_logger()
    while node.context.ok():
        try:
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as error:  # noqa: BLE001
            if not node.context.ok():
                return      # a publish on the context a signal just shut down: a normal stop
            logger.error(f"callback failed, the node goes on: {type(error).__name__}: {error}",
                         throttle_duration_sec=CALLBACK_ERROR_LOG_S)


def stop_with_parent() -> None:
    """Linux: get SIGINT (a normal stop) when the process that started this one dies.

    `ros2 launch` killed by SIGTERM (or SIGKILL) exits at once without stopping its nodes, and
    so does `ros2 run`; without this they run on as orphans.
    """
    if not sys.platform.startswith("linux"):
        return
    try:
        if ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGINT, 0, 0, 0) != 0:
            return
    except (OSError, AttributeError):
        return
    if os.getppid() != _PARENT_PID:      # the parent died before the request took effect
        os.kill(os.getpid(), signal.SIGINT)


def _ignore_further_interrupts() -> None:
    """The node is stopping: a further Ctrl-C would raise KeyboardInterrupt wherever the clean-up
    is, or kill the exit with SIGINT's default action and an error status. Python's table then
    says ignore, which holds also after rclpy's shutdown restores Python's own handler."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:      # not the main thread
        pass


def _clean_up(node, executor) -> None:
    """Stop the executor, destroy the node and shut down; a step interrupted all the same (SIGINT
    not ignored: not the main thread) is tried again."""
    steps = ([executor.shutdown] if executor is not None else []) + \
        ([node.destroy_node] if node is not None else []) + [rclpy.try_shutdown]
    for step in steps:
        for _ in range(3):
            try:
                step()
                break
            except KeyboardInterrupt:
                continue
            except Exception as error:  # noqa: BLE001 - e.g. half destroyed by an interrupted try: go on
                rclpy.logging.get_logger("ehafdi").warning(f"clean-up: {type(error).__name__}: {error}")
                break
