"""The node executables and the ROS 2 command line run as a user runs them, for the tests.

Each command runs in a session of its own, so that a Ctrl-C reaches all of it as a terminal sends
it (to the whole process group) and so that every process it started, orphans included, can be
found and ended afterwards. Output goes to a file (a pipe nobody reads would block a chatty node);
every wait is bounded.
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
NO_ROS2 = ("the ROS 2 command line (ros2) is not on PATH. It and launch are not on PyPI, so this machine's venv "
           "has neither: these tests run in the image (scripts/docker_test.sh) and wherever ros2 is installed "
           "or built from source (docs/user_guide.md, 'The ROS command line, tested')")
NODES = {"simulator_node": "ehafdi_sim", "feature_node": "ehafdi_monitor", "monitor_node": "ehafdi_monitor"}


def ros2_or_skip() -> str:
    path = shutil.which("ros2")
    if path is None:
        pytest.skip(NO_ROS2)
    return path


def readme_commands(prefix: str) -> list[str]:
    """The commands of README.md that start with prefix: lines of its code blocks (a trailing
    comment cut off) and inline code spans, in order, each once."""
    text = README.read_text()
    found = []
    blocks = re.findall(r"^```[a-z]*\n(.*?)^```", text, flags=re.S | re.M)
    for block in blocks:
        for line in block.splitlines():
            line = re.split(r"\s+#", line, maxsplit=1)[0].strip()
            if line.startswith(prefix):
                found.append(line)
    prose = re.sub(r"^```[a-z]*\n.*?^```", "", text, flags=re.S | re.M)
    found += [span.strip() for span in re.findall(r"`([^`\n]+)`", prose) if span.startswith(prefix)]
    return list(dict.fromkeys(found))


def readme_command(prefix: str) -> str:
    """The one README command starting with prefix (the test fails if the README lost it)."""
    commands = readme_commands(prefix)
    assert commands, f"README.md no longer gives a command starting with {prefix!r}"
    return commands[0]


def executable(name: str) -> str:
    """The installed node executable (what `ros2 run` starts), from AMENT_PREFIX_PATH."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        path = os.path.join(prefix, "lib", NODES[name], name)
        if os.path.exists(path):
            return path
    raise FileNotFoundError(f"{name} is not installed (run scripts/setup_env.sh)")


def live_pids_of_session(sid: int) -> list[int]:
    """Processes of session sid that still run (zombies, which only wait to be reaped, excluded)."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z" and int(fields[3]) == sid:
            pids.append(int(entry))
    return pids


def wait_until(predicate, timeout_s: float, period_s: float = 0.1) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return bool(predicate())
        time.sleep(period_s)
    return True


def default_interrupt() -> None:
    """In the child before exec: SIGINT as a terminal or ros2 launch gives it. A test run as a
    background job (a CI script started with &) inherits SIGINT ignored, and a node signalled
    before rclpy installs its handler would ignore it too."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Command:
    """One command line running in its own session, its output in a file."""

    def __init__(self, argv: list[str], log: Path, env: dict | None = None):
        self.argv, self.log = argv, log
        self.started = time.monotonic()
        with open(log, "wb") as out:
            self.popen = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                          env=env, start_new_session=True, preexec_fn=default_interrupt)
        self.pid = self.popen.pid

    def output(self) -> str:
        return self.log.read_bytes().decode(errors="replace")

    def tail(self, n: int = 3000) -> str:
        return f"--- output of {shlex.join(self.argv)} (last {n} characters) ---\n{self.output()[-n:]}"

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match:
        """The first match of pattern in the output; fails with the output if it does not come."""
        found = []
        wait_until(lambda: found.append(re.search(pattern, self.output(), flags=re.M)) or found[-1]
                   or self.popen.poll() is not None, timeout_s)
        match = re.search(pattern, self.output(), flags=re.M)
        assert match, f"no {pattern!r} within {timeout_s} s (exit code {self.popen.poll()})\n{self.tail()}"
        return match

    def ctrl_c(self) -> None:
        """What Ctrl-C in a terminal does: SIGINT to the whole foreground process group."""
        try:
            os.killpg(self.pid, signal.SIGINT)
        except ProcessLookupError:
            pass

    def wait(self, timeout_s: float) -> int:
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{shlex.join(self.argv)} still runs {timeout_s} s later\n{self.tail()}")

    def left_running(self) -> list[int]:
        return live_pids_of_session(self.pid)

    def kill(self) -> None:
        """Everything of the session, at once."""
        for pid in [self.pid, *self.left_running()]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        try:
            self.popen.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass


class Commands:
    """The commands of one test; stop() ends all of them, orphans included (Ctrl-C, then SIGKILL)."""

    def __init__(self, folder: Path):
        self.folder, self.commands = folder, []

    def start(self, command: str | list[str], env: dict | None = None) -> Command:
        argv = shlex.split(command) if isinstance(command, str) else list(command)
        name = re.sub(r"[^\w.-]+", "_", " ".join(argv))[:60]
        started = Command(argv, self.folder / f"{len(self.commands):02d}_{name}.log", env)
        self.commands.append(started)
        return started

    def node(self, name: str, *ros_args: str, env: dict | None = None) -> Command:
        """A node executable as `ros2 run` starts it, with the venv's (or image's) interpreter."""
        return self.start([sys.executable, executable(name), *(("--ros-args", *ros_args) if ros_args else ())],
                          env=env)

    def stop(self) -> None:
        running = [c for c in self.commands if c.popen.poll() is None or c.left_running()]
        for command in running:
            command.ctrl_c()
        wait_until(lambda: all(c.popen.poll() is not None and not c.left_running() for c in running), 15)
        for command in running:
            command.kill()


def stop_ros2_daemon(env: dict | None = None) -> None:
    """`ros2 topic` and `ros2 param` start a daemon per domain id that outlives them."""
    if shutil.which("ros2"):
        subprocess.run(["ros2", "daemon", "stop"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       env=env, timeout=30, check=False)


class Listener:
    """An rclpy participant of the test: health and features of some namespaces and /diagnostics,
    each message with its arrival time (time.time(), to compare with the nodes' log stamps)."""

    def __init__(self, context, namespaces=("eha",), name="cli_listener"):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from ehafdi_common.contract import DIAGNOSTICS, FEATURES, HEALTH
        from ehafdi_msgs.msg import Health, StepFeatures

        # as HEALTH_QOS, but deep: a burst of diagnoses must not overwrite each other here
        every_health = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)

        self.node = Node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.health = {ns: [] for ns in namespaces}
        self.features = {ns: [] for ns in namespaces}
        self.statuses = []                      # (arrival, status name)
        for ns in namespaces:
            prefix = f"/{ns}/" if ns else "/"
            self.node.create_subscription(Health, prefix + HEALTH,
                                          lambda m, ns=ns: self.health[ns].append((time.time(), m)), every_health)
            # volatile: when the feature node published each window, not a replay of its history
            self.node.create_subscription(StepFeatures, prefix + FEATURES,
                                          lambda m, ns=ns: self.features[ns].append((time.time(), m)), 100)
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS,
                                      lambda m: self.statuses.extend((time.time(), s.name) for s in m.status), 100)

    def spin_until(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def log_stamp(match: re.Match) -> float:
    """The wall-clock time of an rcutils log line matched with its '[<seconds>.<nanoseconds>]'."""
    return float(match.group("stamp"))


READY = r"\[(?P<stamp>\d+\.\d+)\] \[(?P<ns>[\w/]*)\.?monitor_node\]: model "   # the monitor's last start-up line
# the monitor's features reader matched a feature node's writer: from here its windows can come
MATCHED = r"\[(?P<stamp>\d+\.\d+)\] \[(?P<ns>[\w/]*)\.?monitor_node\]: features: \d+ publisher\(s\) matched"


# What ros2 topic/param say when the ros2 daemon, just started for the domain, does not list the
# node or topic yet. A user runs the line again; so do the tests.
GRAPH_NOT_YET = ("Could not determine the type for the passed topic", "Node not found")


def start_once_the_graph_knows(commands: Commands, argv, expect: str, timeout_s: float, env=None) -> Command:
    """Start a ros2 command line and wait for expect in its output; run it again while it ends
    saying the graph does not have its node or topic yet."""
    deadline = time.monotonic() + timeout_s
    while True:
        command = commands.start(argv, env=env)
        wait_until(lambda: re.search(expect, command.output(), flags=re.M) or command.popen.poll() is not None,
                   max(1.0, deadline - time.monotonic()))
        if re.search(expect, command.output(), flags=re.M):
            return command
        if not any(text in command.output() for text in GRAPH_NOT_YET) or time.monotonic() > deadline:
            raise AssertionError(f"no {expect!r} within {timeout_s} s\n{command.tail()}")
        time.sleep(1.0)


# Fixtures of the command-line and process tests (tests/cli and tests/launch import them in their
# conftest.py): commands in sessions of their own, ended after the test whatever happened, and the
# ros2 daemon of the test's domain stopped; rclpy listeners on the test's private Context.
@pytest.fixture
def commands(tmp_path, ros_domain_id):
    started = Commands(tmp_path)
    try:
        yield started
    finally:
        started.stop()
        stop_ros2_daemon(dict(os.environ))


@pytest.fixture
def listener_factory(ros_context):
    made = []

    def make(namespaces=("eha",)):
        made.append(Listener(ros_context, namespaces, name=f"cli_listener_{len(made)}"))
        return made[-1]

    yield make
    for listener in made:
        listener.close()
