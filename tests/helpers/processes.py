"""Node processes for the attack tests: the installed executables (what `ros2 run` starts), their
memory, signals, restarts, and an independent rclpy participant that watches them."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from .ros import spin_until, status_values

EXECUTABLES = {"simulator_node": "ehafdi_sim", "feature_node": "ehafdi_monitor", "monitor_node": "ehafdi_monitor",
               "ehafdi-simulate": "ehafdi_sim", "ehafdi-history": "ehafdi_monitor", "ehafdi-stack": "ehafdi_bringup"}


def executable(name: str) -> str:
    """The installed entry point of a node or console script (ehafdi-*), from AMENT_PREFIX_PATH."""
    package = EXECUTABLES.get(name, "ehafdi_tools")      # ehafdi-train, -eval, -report, -bench
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        path = os.path.join(prefix, "lib", package, name)
        if os.path.exists(path):
            return path
    raise FileNotFoundError(f"{name} is not installed (run scripts/setup_env.sh)")


def rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/status") as status:
        line = next(line for line in status if line.startswith("VmRSS:"))
    return int(line.split()[1]) / 1024


class NodeProcess:
    """One node executable in namespace /eha, restartable with the same arguments."""

    def __init__(self, name: str, *parameters: str, namespace: str = "eha", ros_args=()):
        self.name, self.namespace = name, namespace
        self.args = [sys.executable, executable(name), "--ros-args", "-r", f"__ns:=/{namespace}", *ros_args]
        for p in parameters:
            self.args += ["-p", p]
        self.process: subprocess.Popen | None = None
        self.start()

    def start(self) -> None:
        # stderr to a file: a pipe nobody reads would block a chatty node
        self.log = open(os.devnull if os.environ.get("EHAFDI_TEST_QUIET_NODES") else _log_path(self.name), "ab")
        # SIGINT as a terminal gives it, even when the tests run as a background job (which ignores it)
        self.process = subprocess.Popen(self.args, stdout=subprocess.DEVNULL, stderr=self.log,
                                        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def rss_mib(self) -> float:
        return rss_mib(self.pid)

    def signal(self, sig) -> None:
        self.process.send_signal(sig)

    def kill9(self) -> None:
        self.process.send_signal(signal.SIGKILL)
        self.process.wait(timeout=10)

    def restart(self) -> None:
        if self.alive():
            self.kill9()
        self.start()

    def stderr_tail(self, n: int = 2000) -> str:
        try:
            with open(self.log.name, "rb") as f:
                return f.read().decode(errors="replace")[-n:]
        except OSError:
            return ""

    def stop(self) -> int | None:
        """SIGINT (a normal stop), SIGKILL if it does not stop; the exit code."""
        if self.process is None:
            return None
        if self.process.poll() is None:
            try:
                os.kill(self.pid, signal.SIGCONT)        # a stopped process cannot handle SIGINT
                self.process.send_signal(signal.SIGINT)
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10)
        self.log.close()
        return self.process.returncode


def _log_path(name: str) -> str:
    folder = os.path.join(os.environ.get("ROS_HOME", "/tmp"), "attack-logs")
    os.makedirs(folder, exist_ok=True)
    return os.path.join(folder, f"{name}-{os.getpid()}-{time.monotonic_ns()}.log")


def interrupt_all(popens, timeout_s: float = 20.0) -> list:
    """SIGINT to every subprocess.Popen still running, all at once (so they shut down together, as
    a launch's Ctrl-C does), then wait; one that does not exit in timeout_s is killed. Exit codes."""
    popens = list(popens)
    for proc in popens:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    codes = []
    for proc in popens:
        try:
            codes.append(proc.wait(timeout=timeout_s))
        except subprocess.TimeoutExpired:
            proc.kill()
            codes.append(proc.wait(timeout=10))
    return codes


def stop_all(processes) -> list:
    """Stop every process (also after a failed test); their exit codes."""
    codes = []
    for p in processes:
        try:
            codes.append(p.stop())
        except Exception as error:  # noqa: BLE001 - clean up the others all the same
            codes.append(repr(error))
    return codes


class Observer:
    """An independent participant: health (latched), features, /diagnostics statuses by name."""

    def __init__(self, context, namespace: str = "eha", name: str = "observer"):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        from ehafdi_common.contract import DIAGNOSTICS_QOS, FEATURES_QOS, HEALTH_QOS
        from ehafdi_msgs.msg import Health, StepFeatures

        self.context = context
        self.node = Node(name, namespace=namespace, context=context)
        self.health, self.features, self.statuses = [], [], {}
        self.node.create_subscription(Health, "health", self._on_health, HEALTH_QOS)
        self.node.create_subscription(StepFeatures, "features", self.features.append, FEATURES_QOS)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, DIAGNOSTICS_QOS)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def _on_health(self, msg) -> None:
        self.health.append((time.monotonic(), msg))

    def _on_diagnostics(self, msg) -> None:
        now = time.monotonic()
        for s in msg.status:
            self.statuses.setdefault(s.name, []).append((now, s))

    def spin_until(self, predicate, timeout_s: float = 10.0) -> bool:
        return spin_until(self.executor, predicate, timeout_s=timeout_s)

    def wait(self, seconds: float) -> None:
        spin_until(self.executor, lambda: False, timeout_s=seconds)

    def last(self, name: str, after: float = 0.0):
        """The last status of that name received after the given monotonic time, or None."""
        got = [s for t, s in self.statuses.get(name, []) if t > after]
        return got[-1] if got else None

    def level(self, name: str, after: float = 0.0):
        s = self.last(name, after)
        return None if s is None else s.level

    def values(self, name: str, after: float = 0.0) -> dict:
        s = self.last(name, after)
        return {} if s is None else status_values(s)

    def wait_level(self, name: str, level: bytes, timeout_s: float, after: float | None = None) -> float | None:
        """Seconds until a status of that name at that level arrives (after `after`), None if not."""
        start = time.monotonic()
        after = start if after is None else after
        if self.spin_until(lambda: self.level(name, after) == level, timeout_s):
            return time.monotonic() - start
        return None

    def health_after(self, t: float) -> list:
        return [m for arrived, m in self.health if arrived > t]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
