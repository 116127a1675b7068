"""ROS 2 simulator node: one EHA in real (or accelerated) time, publishing its sensor streams.

A thin wrapper around ehafdi_sim.core.simulator: the parameters are its SETTINGS, checked in the
on-set callback and applied in the post-set callback; ActuatorStream makes the blocks, Pacer says
when, simulator_status decides the /diagnostics status. The blocks are paced and published by a
thread of the node's own, because an executor wake-up costs rclpy about 0.5 ms: at 100 blocks a
second that alone was 5 % of a core. The thread runs only while an executor spins the node (a
heartbeat timer), so a node that is not spun, or is removed from its executor, publishes nothing.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import Float64

from ehafdi_common.contract import (
    ACTUATOR_STATE,
    CMD_POSITION,
    DIAGNOSTICS,
    DIAGNOSTICS_PERIOD_S,
    DIAGNOSTICS_QOS,
    SENSOR_QOS,
    SENSOR_TOPICS,
    SUPPLY_PRESSURE,
    SUPPLY_PRESSURE_QOS,
    actuator_name,
)
from ehafdi_common.diagnostics import diagnostic_status, publish_statuses, status_name
from ehafdi_common.node_runner import spin
from ehafdi_common.parameters import declare_table
from ehafdi_common.sample_block_wire import serialized_sample_block
from ehafdi_msgs.msg import ActuatorState, SampleBlock
from ehafdi_physics.parameters import ParameterError
from ehafdi_sim.core.pacing import Pacer, effective_block_s, tick_period_s
from ehafdi_sim.core.simulator import SETTINGS, ActuatorStream, SimulatorConfig, simulator_status

MAX_LOGGED_REASON_CHARS = 300
MAX_STATE_RATE_HZ = 100.0             # actuator_state messages per wall second at most
HEARTBEAT_S = 0.25                    # the executor's sign of life for the publishing thread
HEARTBEAT_TIMEOUT_S = 0.6
LEGACY_FRACTIONS = {"clogging": "clogging_pct", "gain_loss": "gain_loss_pct"}   # before percent, start-up only


PARAMETERS = SETTINGS     # the node's one table: name -> ParameterSpec (ehafdi_sim.core.simulator)


class SimulatorNode(Node):
    """Parameters, pacing thread and publishing here; the actuator in ActuatorStream."""

    def __init__(self, **node_kwargs):
        super().__init__("simulator_node", **node_kwargs)
        values = declare_table(self, PARAMETERS)
        legacy = self._legacy_fractions()
        if legacy:
            self.set_parameters([Parameter(name, value=value) for name, value in legacy.items()])
            values.update(legacy)
        self.config = SimulatorConfig.from_values(values)   # draws the unit: a bad tolerance_file ends here
        self.unit_serial = self.config.unit_serial(actuator_name(self))
        self.get_logger().info(f"unit {self.unit_serial}: {self.config.unit_text()}")
        self.stream = ActuatorStream(self.config)       # loads the compiled kernel before any clock runs
        self.pacer = Pacer(self.config["real_time_factor"], self._block_s(self.config))
        self._lock = threading.Lock()                   # the stream and pacer: executor thread vs publisher
        for warning in self.config.warnings():
            self.get_logger().warning(warning)
        self.requested_changes = self.accepted_changes = 0
        self._refused_seen, self._last_refusal_s, self._last_stall_s = 0, None, None
        self.add_pre_set_parameters_callback(self._count_request)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.publishers_ = {topic: self.create_publisher(SampleBlock, topic, SENSOR_QOS) for topic in SENSOR_TOPICS}
        self.state_publisher = self.create_publisher(ActuatorState, ACTUATOR_STATE, 10)
        self.pressure_publisher = self.create_publisher(FluidPressure, SUPPLY_PRESSURE, SUPPLY_PRESSURE_QOS)
        self._pressure_message = FluidPressure(fluid_pressure=math.nan)
        self._pressure_due_s = -math.inf
        self._state_message = ActuatorState()
        self.clock_publisher = self.create_publisher(ClockMsg, "/clock", 10) if self.config["publish_clock"] else None
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.create_subscription(Float64, CMD_POSITION, self._on_position_command, 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self.publish_diagnostics, clock=steady)
        self._heartbeat_s = None
        self.create_timer(HEARTBEAT_S, self._heartbeat, clock=steady)
        # Stamps count from this epoch: zero when we own /clock, the node's time at the first block otherwise.
        self._epoch_ns = 0 if self.clock_publisher else None
        self.failure = ""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="simulator_blocks", daemon=True)
        self._thread.start()

    # The names other code reads.
    actuator = property(lambda self: self.stream.actuator)
    schedule = property(lambda self: self.stream.schedule)
    sim_time_s = property(lambda self: self.stream.sim_time_s)
    sample_index = property(lambda self: self.stream.sample_index)
    rate_hz = property(lambda self: self.stream.rate_hz)
    rejected_commands = property(lambda self: self.stream.refused_commands)
    refused_changes = property(lambda self: self.requested_changes - self.accepted_changes)

    def _legacy_fractions(self) -> dict:
        """Start-up values of the old fraction parameters (clogging:=0.12) as percent, with a warning."""
        out = {}
        for old, new in LEGACY_FRACTIONS.items():
            override = self._parameter_overrides.get(old)
            if override is not None and new not in self._parameter_overrides:
                out[new] = float(override.value) * 100.0
                self.get_logger().warning(f"parameter '{old}' ({override.value!r}, a fraction) is now '{new}' in "
                                          f"percent: using {new} = {out[new]:g}")
        return out

    @staticmethod
    def _block_s(config: SimulatorConfig) -> float:
        return effective_block_s(config["block_period_s"], config["real_time_factor"])

    # Parameters: count, check, apply.
    def _count_request(self, parameters):
        self.requested_changes += sum(p.name in SETTINGS for p in parameters)
        return []       # declare_table's pre-set callback returns the request (as declared) to set

    def _check_parameters(self, parameters) -> SetParametersResult:
        """Refuse what the descriptors cannot express; _apply_parameters applies the rest."""
        try:
            self.config.updated({p.name: p.value for p in parameters if p.name in SETTINGS})
        except ParameterError as error:
            reason = str(error)
            if len(reason) > MAX_LOGGED_REASON_CHARS:     # /rosout keeps its lines: never a caller's megabyte
                reason = f"{reason[:MAX_LOGGED_REASON_CHARS]}... ({len(reason)} characters)"
            self.get_logger().warning(f"parameter change refused: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        """Accepted changes, from the next block on."""
        updates = {p.name: p.value for p in parameters if p.name in SETTINGS}
        if not updates:
            return
        config = self.config.updated(updates)
        now = time.monotonic()
        with self._lock:
            self.stream.configure(config)
            if config["real_time_factor"] != self.config["real_time_factor"]:
                self.pacer.set_factor(config["real_time_factor"], now, self.stream.sim_time_s)
            self.pacer.set_block(self._block_s(config))
            if config["publish_clock"] and self.clock_publisher is None:
                self.clock_publisher = self.create_publisher(ClockMsg, "/clock", 10)
            elif not config["publish_clock"] and self.clock_publisher is not None:
                self.destroy_publisher(self.clock_publisher)
                self.clock_publisher = None
            self.config = config
        self.accepted_changes += len(updates)
        self.get_logger().info("set " + ", ".join(f"{k}={v!r}" for k, v in updates.items()))
        if "step_amplitude_m" in updates:
            for warning in config.warnings():
                self.get_logger().warning(warning)
        block_s = self._block_s(config)
        if updates.keys() & {"block_period_s", "real_time_factor"} and block_s != config["block_period_s"]:
            self.get_logger().info(f"blocks of {block_s:g} s at {config['real_time_factor']:g}x: at most "
                                   f"{config['real_time_factor'] / block_s:.0f} blocks per second per topic")

    def _on_position_command(self, msg: Float64) -> None:
        with self._lock:
            accepted = self.stream.hold(msg.data)
        if not accepted:
            limit = self.stream.actuator.params.jack_max_m
            self.get_logger().warning(f"position command {msg.data!r} m refused: outside +-{limit} m")

    # The publishing thread.
    def _heartbeat(self) -> None:
        self._heartbeat_s = time.monotonic()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                beat = self._heartbeat_s
                if beat is not None and time.monotonic() - beat < HEARTBEAT_TIMEOUT_S:
                    with self._lock:
                        self._tick(time.monotonic())
                        wait = tick_period_s(self.pacer.block_s, self.pacer.real_time_factor)
                else:
                    wait = HEARTBEAT_S / 2
                self._stop.wait(wait)
        except Exception as error:  # noqa: BLE001 - shutdown took the context away: stop quietly
            if self.context.ok():
                self.failure = f"{type(error).__name__}: {error}"
                self.get_logger().error(f"simulator stopped: {self.failure}")

    def _tick(self, now: float) -> None:
        tick = self.pacer.tick(now, self.stream.sim_time_s)
        rate = self.stream.rate_hz
        if tick.skipped_s:
            self.stream.skip(int(round(tick.skipped_s * rate)))
            self._last_stall_s = now
            self.get_logger().warning(f"stalled: {tick.skipped_s:.2f} s of samples skipped, the stream restarts "
                                      f"at the clock")
        if tick.slowed_s:
            self.get_logger().warning(f"cannot keep {self.pacer.real_time_factor:g}x real time: "
                                      f"{self.pacer.slowed_s:.2f} s behind so far", throttle_duration_sec=5.0)
        n = max(1, int(round(self.pacer.block_s * rate)))
        for _ in range(tick.blocks):
            self._publish(self.stream.next_block(n))
            self.pacer.published(now, n / rate)

    @property
    def epoch_ns(self) -> int:
        """The time of sample 0 (stamps are epoch + index x period); until the first block, the
        epoch it would get if it started now."""
        return self.get_clock().now().nanoseconds if self._epoch_ns is None else self._epoch_ns

    def _publish(self, block) -> None:
        if self._epoch_ns is None:     # a block is published once its last sample is due: sample 0 was a block ago
            self._epoch_ns = self.get_clock().now().nanoseconds - int(round(block.command_m.size * block.period_s * 1e9))
        stamp_ns = self._epoch_ns + int(round(block.first_index * block.period_s * 1e9))
        for topic, values in zip(SENSOR_TOPICS, (block.command_m, block.jack_m, block.spool_m)):
            self.publishers_[topic].publish(serialized_sample_block(stamp_ns, block.first_index, block.period_s,
                                                                    values))
        self._publish_state(block)
        self._publish_pressure(stamp_ns)
        if self.clock_publisher is not None:
            end_ns = stamp_ns + int(round(block.command_m.size * block.period_s * 1e9))
            self.clock_publisher.publish(ClockMsg(clock=Time(nanoseconds=end_ns).to_msg()))

    def _publish_state(self, block) -> None:
        period_s = self.config["state_period_s"]
        if period_s <= 0:
            return
        every = max(1, int(round(max(period_s, self.pacer.real_time_factor / MAX_STATE_RATE_HZ) / block.period_s)))
        first = -(-block.first_index // every) * every
        msg = self._state_message      # one instance, refilled: building a message costs more than sending it
        for index in range(first, block.first_index + block.command_m.size, every):
            k = index - block.first_index
            msg.sample_index = index
            msg.command_m, msg.jack_m, msg.spool_m = (float(block.command_m[k]), float(block.jack_m[k]),
                                                      float(block.spool_m[k]))
            msg.jack_true_m, msg.spool_true_m = float(block.jack_true_m[k]), float(block.spool_true_m[k])
            msg.clogging_pct, msg.gain_loss_pct = block.damage_pct["clogging"], block.damage_pct["gain_loss"]
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                self._epoch_ns + int(round(index * block.period_s * 1e9)), 10**9)
            self.state_publisher.publish(msg)

    def _publish_pressure(self, stamp_ns: int) -> None:
        """The system pressure transducer, read as exact (its error is far below what moves a
        diagnosis): once every supply_pressure_period_s of wall time, at once after a change. Its
        own rate, not the state's: the monitor needs a recent reading, not one per state sample."""
        period_s = self.config["supply_pressure_period_s"]
        pressure_pa = self.config["supply_pressure_mpa"] * 1e6
        now = time.monotonic()
        if period_s <= 0 or (now < self._pressure_due_s and pressure_pa == self._pressure_message.fluid_pressure):
            return
        self._pressure_due_s = now + period_s
        pressure = self._pressure_message
        pressure.header.stamp.sec, pressure.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        pressure.fluid_pressure = pressure_pa
        self.pressure_publisher.publish(pressure)

    # Diagnostics.
    def status(self, now: float | None = None):
        now = time.monotonic() if now is None else now
        refused = self.refused_changes + self.rejected_commands
        if refused != self._refused_seen:
            self._refused_seen, self._last_refusal_s = refused, now
        with self._lock:
            p, stream = self.pacer, self.stream
            return simulator_status(
                now_s=now, requested_factor=p.real_time_factor, achieved_factor=p.achieved_factor(now),
                lag_s=p.lag_s, block_s=p.block_s, stalls=p.stalls, skipped_s=p.skipped_s, slowed_s=p.slowed_s,
                last_stall_s=self._last_stall_s, refused_commands=stream.refused_commands,
                refused_changes=self.refused_changes, accepted_changes=self.accepted_changes,
                last_refusal_s=self._last_refusal_s, config=self.config, damage_pct=stream.damage_pct(),
                sim_time_s=stream.sim_time_s, running=p.started, failure=self.failure, unit_serial=self.unit_serial)

    def on_diagnostics_period(self) -> list:
        """The statuses to publish this diagnostics period (ehafdi_common.diagnostics.share_diagnostics)."""
        name = actuator_name(self)
        return [diagnostic_status(self.status(), status_name(name, "simulator"), name)]

    def publish_diagnostics(self) -> None:
        publish_statuses(self, self.diagnostics_publisher, self.on_diagnostics_period())

    def destroy_node(self):
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        return super().destroy_node()


def main(args=None) -> int:
    return spin(SimulatorNode, args)


if __name__ == "__main__":
    sys.exit(main())
