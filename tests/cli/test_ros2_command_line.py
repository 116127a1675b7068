"""The README's ROS 2 command lines, run exactly as written, wherever `ros2` is on PATH: in the
image (scripts/docker_test.sh), on a machine with ROS 2 installed, or with the command line built
from source on the venv. Elsewhere (this project's CI: ros2 and launch are not on PyPI) they skip
and say so. Each runs on its own ROS_DOMAIN_ID, bounded in time, every process ended afterwards.
"""
import re
import signal
import time

import pytest
from cli.cli_support import readme_command, readme_commands, ros2_or_skip, start_once_the_graph_knows

START_S = 120.0     # six processes importing torch and numba on two busy cores take up to ~30 s
STOP_S = 15.0       # ros2 launch: SIGINT, then SIGTERM after 5 s and SIGKILL after 10 s


def test_the_readme_gives_the_command_lines_these_tests_run():
    """Runs everywhere: the lines the tests below take from the README are there."""
    assert len(readme_commands("ros2 run ")) >= 3
    for prefix in ("ros2 launch ehafdi_bringup eha_fdi.launch.py", "ros2 launch ehafdi_bringup two_actuators.launch.py",
                   "ros2 topic echo /eha/health", "ros2 param set /eha/simulator_node ",
                   "ros2 interface show ehafdi_msgs/msg/Health"):
        readme_command(prefix)


def test_interface_show_expands_the_standard_types():
    ros2_or_skip()
    from subprocess import run
    done = run(readme_command("ros2 interface show ").split(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    # the nested std_msgs and builtin_interfaces types (found in the venv's ament index natively)
    assert re.search(r"^std_msgs/Header header", done.stdout, flags=re.M)
    assert re.search(r"^\s+builtin_interfaces/Time stamp", done.stdout, flags=re.M)
    assert re.search(r"^FaultHealth clogging", done.stdout, flags=re.M)
    assert re.search(r"^\s+uint8 level", done.stdout, flags=re.M)


def test_ros2_run_of_each_node_diagnoses_and_stops_on_ctrl_c(commands, listener_factory):
    ros2_or_skip()
    lines = [line for line in readme_commands("ros2 run ") if "--ros-args" not in line][:3]
    assert sorted(line.split()[-1] for line in lines) == ["feature_node", "monitor_node", "simulator_node"]
    listener = listener_factory(("",))          # a bare ros2 run has no namespace: /health
    runs = [commands.start(line) for line in lines]
    assert listener.spin_until(lambda: len(listener.health[""]) >= 2, START_S), "\n".join(r.tail() for r in runs)
    for run in runs:
        run.ctrl_c()
    for run in runs:
        assert run.wait(STOP_S) == 0, run.tail()
        assert not run.left_running(), run.tail()


def launch(commands, line_prefix):
    return commands.start(readme_command(line_prefix))


def test_launch_then_topic_echo_and_param_set(commands, listener_factory):
    """The user's walk: launch, echo the latched health, set a fault, see it in health, Ctrl-C."""
    ros2_or_skip()
    listener = listener_factory(("eha",))
    running = launch(commands, "ros2 launch ehafdi_bringup eha_fdi.launch.py")
    assert listener.spin_until(lambda: listener.health["eha"], START_S), running.tail()

    echo = start_once_the_graph_knows(commands, readme_command("ros2 topic echo /eha/health"),
                                      r"^clogging:\n\s+level: \d", 60)      # latched: at once
    param = start_once_the_graph_knows(commands, readme_command("ros2 param set /eha/simulator_node "),
                                       r"^Set parameter successful", 60)
    percent = float(readme_command("ros2 param set /eha/simulator_node ").split()[-1])
    level = 0 if percent < 5 else 1 if percent < 10 else 2 if percent < 15 else 3
    shown = echo.wait_for(rf"^clogging:\n\s+level: {level}\n\s+magnitude_pct: ([-+\d.e]+)", 30)
    assert abs(float(shown.group(1)) - percent) < 0.5, echo.tail()
    echo.ctrl_c()
    echo.wait(STOP_S)
    assert "Traceback" not in echo.output(), echo.tail()

    running.ctrl_c()
    assert running.wait(STOP_S) == 0, running.tail()
    assert not running.left_running(), running.tail()
    assert len(re.findall(r"process has finished cleanly", running.output())) == 3, running.tail()


def test_sigterm_to_launch_leaves_no_node_running(commands, listener_factory):
    """docker stop sends SIGINT now, but SIGTERM (kill's default) ends ros2 launch at once without
    stopping its nodes; node_runner's parent-death signal stops them."""
    ros2_or_skip()
    listener = listener_factory(("eha",))
    running = launch(commands, "ros2 launch ehafdi_bringup eha_fdi.launch.py")
    assert listener.spin_until(lambda: listener.health["eha"], START_S), running.tail()
    nodes = running.left_running()
    assert len(nodes) >= 4, nodes          # the launch and its three nodes
    running.popen.send_signal(signal.SIGTERM)
    running.wait(STOP_S)
    deadline = time.monotonic() + STOP_S
    while running.left_running() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not running.left_running(), f"still running after SIGTERM to ros2 launch: {running.left_running()}"


def test_two_actuators_launch(commands, listener_factory):
    ros2_or_skip()
    line = readme_command("ros2 launch ehafdi_bringup two_actuators.launch.py")
    shown = commands.start(line + " --show-args")
    assert shown.wait(60) == 0, shown.tail()
    assert "'params_file'" in shown.output() and "'namespace'" not in shown.output(), shown.tail()

    listener = listener_factory(("left_aileron", "right_aileron"))
    running = commands.start(line)
    assert listener.spin_until(lambda: all(listener.health.values()), START_S), running.tail()
    running.ctrl_c()
    assert running.wait(STOP_S) == 0, running.tail()
    assert len(re.findall(r"process has finished cleanly", running.output())) == 6, running.tail()
    assert not running.left_running(), running.tail()


@pytest.mark.parametrize("line", ["ros2 launch ehafdi_bringup eha_fdi.launch.py --show-args"])
def test_launch_arguments_are_the_documented_ones(commands, line):
    ros2_or_skip()
    shown = commands.start(line)
    assert shown.wait(60) == 0, shown.tail()
    assert re.findall(r"^\s+'(\w+)':", shown.output(), flags=re.M) == ["namespace", "params_file", "command_profile",
                                                                      "step_tests"], shown.tail()
