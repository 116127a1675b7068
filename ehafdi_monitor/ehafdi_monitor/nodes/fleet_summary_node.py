"""The fleet summary node: every actuator's health status in, the fleet's view out on /fleet_health."""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ehafdi_common.contract import (
    DIAGNOSTICS,
    DIAGNOSTICS_PERIOD_S,
    FLEET_DIAGNOSTICS_DEPTH_PER_ACTUATOR,
    FLEET_HEALTH,
    FLEET_HEALTH_QOS,
)
from ehafdi_common.diagnostics import status_name
from ehafdi_common.parameter_table import ParameterSpec
from ehafdi_common.parameters import declare_table
from ehafdi_monitor.core.health.fleet import FleetSummary, status_of, summarise
from ehafdi_msgs.msg import FleetHealth

STATUS_TIMEOUT_S = 3.0 * DIAGNOSTICS_PERIOD_S    # three missed statuses: the monitor or its link is gone


PARAMETERS = {  # the node's one table: name -> ParameterSpec (ehafdi_common.parameter_table)
    "actuators": ParameterSpec([""], description="the fleet's actuators (namespaces); [\'\']: every actuator heard",
                               read_only=True),
    "status_timeout_s": ParameterSpec(STATUS_TIMEOUT_S, 0.1, 3600.0, "s", "an actuator whose health status has not "
                                      "come for this long counts STALE"),
}


def levels_of(summary: FleetSummary) -> dict:
    """{actuator: level}: what a change of the fleet's state is (the order within a level is not)."""
    return {v.name: v.level for v in summary.actuators}


class FleetSummaryNode(Node):
    """Reads every actuator's "<actuator>: EHA health" status on /diagnostics; publishes the fleet
    view on /fleet_health (latched) once a diagnostics period and whenever a level changes."""

    def __init__(self, actuators: tuple[str, ...] = (), on_summary=None, **node_kwargs):
        overrides = list(node_kwargs.pop("parameter_overrides", []))
        if actuators:
            overrides.append(Parameter("actuators", value=list(actuators)))
        super().__init__("fleet_summary", parameter_overrides=overrides, **node_kwargs)
        values = declare_table(self, PARAMETERS)
        self.expected = tuple(a for a in values["actuators"] if a)
        self.status_timeout_s = values["status_timeout_s"]
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.on_summary = on_summary
        self.heard = {}
        self.last: FleetSummary | None = None
        self._levels = None
        self.publisher = self.create_publisher(FleetHealth, FLEET_HEALTH, FLEET_HEALTH_QOS)
        depth = max(50, FLEET_DIAGNOSTICS_DEPTH_PER_ACTUATOR * len(self.expected))
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics,
                                 QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE))
        self.timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self.publish_summary,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _apply_parameters(self, parameters) -> None:
        for p in parameters:
            if p.name == "status_timeout_s":
                self.status_timeout_s = p.value

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        for status in msg.status:
            actuator = status.hardware_id
            if status.name != status_name(actuator, "EHA health") or not actuator:
                continue
            if self.expected and actuator not in self.expected:
                continue
            level = status.level[0] if isinstance(status.level, (bytes, bytearray)) else int(status.level)
            self.heard[actuator] = status_of(level, status.message, {kv.key: kv.value for kv in status.values},
                                             now)
        levels = self._current_levels(now)
        if levels != self._levels:
            self.publish_summary()

    def _current_levels(self, now: float) -> dict:
        return levels_of(summarise(self.expected, self.heard, now, self.status_timeout_s))

    def publish_summary(self) -> None:
        now = time.monotonic()
        summary = summarise(self.expected, self.heard, now, self.status_timeout_s)
        self.last = summary
        self._levels = levels_of(summary)
        msg = FleetHealth(actuators=len(summary.actuators), ok=summary.counts.get(0, 0),
                          warn=summary.counts.get(1, 0), error=summary.counts.get(2, 0),
                          stale=summary.counts.get(3, 0), status_timeout_s=float(self.status_timeout_s),
                          names=[v.name for v in summary.actuators], statuses=[v.level for v in summary.actuators],
                          damage_pct=[float(v.damage_pct) for v in summary.actuators])
        worst = summary.worst
        if worst is not None:
            msg.worst_actuator, msg.worst_status, msg.worst_message = worst.name, worst.level, worst.message
        msg.header.stamp = self.get_clock().now().to_msg()
        self.publisher.publish(msg)
        if self.on_summary is not None:
            self.on_summary(summary)
