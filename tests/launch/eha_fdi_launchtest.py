"""launch_testing test of eha_fdi.launch.py: the three nodes come up, health comes on /eha/health,
every node's status on /diagnostics, and at the shutdown every process exits with status 0. With
EHAFDI_LAUNCH_PROFILE=gentle or active the launch flies that preset with no step test
(command_profile:=..., step_tests:=false), and health comes from operational windows.

Run by tests/launch/test_launch_files.py through `launch_test`, or alone:
`launch_test tests/launch/eha_fdi_launchtest.py`. (Not named test_*.py: pytest must not collect it
itself, since launch_testing 3.4's pytest plugin does not load under the venv's pytest 9.)
"""
import os
import time
import unittest

import launch
import launch_testing
import launch_testing.actions
import launch_testing.asserts
import rclpy
from ament_index_python.packages import get_package_share_directory
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource

START_S = 120.0     # three processes importing torch and numba on two busy cores
PROFILE = os.environ.get("EHAFDI_LAUNCH_PROFILE", "steps")
STATUSES = {"eha: simulator", "eha/feature_node: sensor input", "eha: EHA health"}


def generate_test_description():
    path = os.path.join(get_package_share_directory("ehafdi_bringup"), "launch", "eha_fdi.launch.py")
    flight = {} if PROFILE == "steps" else {"command_profile": PROFILE, "step_tests": "false"}
    return launch.LaunchDescription([IncludeLaunchDescription(PythonLaunchDescriptionSource(path),
                                                              launch_arguments=flight.items()),
                                     launch_testing.actions.ReadyToTest()])


class TestTheNodeSetRuns(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("launch_test_listener")

    @classmethod
    def tearDownClass(cls):
        cls.node.destroy_node()
        rclpy.shutdown()

    def test_health_and_every_status_come(self):
        from diagnostic_msgs.msg import DiagnosticArray

        from ehafdi_common.contract import HEALTH_QOS
        from ehafdi_msgs.msg import Health, StepFeatures

        health, names = [], set()
        self.node.create_subscription(Health, "/eha/health", health.append, HEALTH_QOS)
        self.node.create_subscription(DiagnosticArray, "/diagnostics",
                                      lambda m: names.update(s.name for s in m.status), 50)
        deadline = time.monotonic() + START_S
        while time.monotonic() < deadline and not (health and STATUSES <= names):
            rclpy.spin_once(self.node, timeout_sec=0.1)
        self.assertTrue(health, "no health on /eha/health")
        self.assertLessEqual(STATUSES, names)
        self.assertIn(health[-1].verdict, (Health.VERDICT_DIAGNOSED, Health.VERDICT_UNKNOWN))
        kind = StepFeatures.WINDOW_STEP if PROFILE == "steps" else StepFeatures.WINDOW_OPERATIONAL
        self.assertEqual(health[-1].window_kind, kind)


@launch_testing.post_shutdown_test()
class TestEveryNodeStopsCleanly(unittest.TestCase):

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
