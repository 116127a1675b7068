"""ROS 2 feature node: aligns the three sensor streams, cuts step windows, publishes their features,
and, when asked, windows of ordinary operation for the in-flight diagnosis.

Thin wrapper: alignment is core.alignment, windows (with their pre-step rest and the repair of lost
samples and spikes) are core.windowing and core.repair, operational windows core.windows
.operational, features are core.features, the nominal
features (normalisation) come from the model file's metadata. It keeps the raw sensor blocks of
the last evidence_keep_s for the monitor's evidence files, and gives a span of them on
~/evidence_blocks.
"""

from __future__ import annotations

import array
import math
import sys
import time
from functools import partial

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ehafdi_common.contract import (
    DIAGNOSTICS,
    DIAGNOSTICS_PERIOD_S,
    DIAGNOSTICS_QOS,
    FEATURES,
    FEATURES_QOS,
    SENSOR_QOS,
    SENSOR_TOPICS,
    actuator_name,
)
from ehafdi_common.diagnostics import diagnostic_status, publish_statuses, status_name
from ehafdi_common.node_runner import spin
from ehafdi_common.parameter_table import ParameterSpec
from ehafdi_common.parameters import ChangeCounter, declare_table
from ehafdi_common.sample_block_wire import WireError, parse_sample_block
from ehafdi_monitor.core.cascade.model_file import ModelFileError, load_model
from ehafdi_monitor.core.diagnosis.diagnoser import resolve_model_path
from ehafdi_monitor.core.health.evidence import EvidenceRing, pack_blocks
from ehafdi_monitor.core.health.status import RecentCounts, sensor_input_status
from ehafdi_monitor.core.windows.alignment import feed_windower, node_aligner
from ehafdi_monitor.core.windows.features import FEATURE_NAMES, N_FEATURES, normalise
from ehafdi_monitor.core.windows.operational import (
    OPERATIONAL_OVERLAP,
    OperationalWindow,
    check_operational,
    node_operational_windower,
)
from ehafdi_monitor.core.windows.windowing import (
    END_STOP_MARGIN_M,
    MIN_STEP_M,
    PRE_STEP_S,
    WINDOW_S,
    Window,
    node_windower,
    window_features,
)
from ehafdi_msgs.msg import SampleBlock, StepFeatures
from ehafdi_msgs.srv import EvidenceBlocks

PROBLEM_MEMORY_S = 5.0       # input problems keep the status at WARN this long

PARAMETERS = {  # the node's one table: name -> ParameterSpec (ehafdi_common.parameter_table)
    "window_s": ParameterSpec(WINDOW_S, 0.01, 10.0, "s", "response window after a step", read_only=True),
    "pre_step_s": ParameterSpec(PRE_STEP_S, 0.0, 1.0, "s", "rest before the step instant sent with each window (the "
                                "diagnosis replays it)", read_only=True),
    "min_step_m": ParameterSpec(MIN_STEP_M, 1e-6, 0.1, "m", "smallest command change taken as a step test",
                                read_only=True),
    "end_stop_margin_m": ParameterSpec(END_STOP_MARGIN_M, 0.0, 0.05, "m", "window invalid when the jack comes this "
                                       "close to an end stop", read_only=True),
    "operational_window_s": ParameterSpec(0.0, 0.0, 6.0, "s", "windows of ordinary operation (any command) cut this "
                                          "long for the in-flight diagnosis; 0: none, step windows only",
                                          read_only=True),
    "operational_overlap": ParameterSpec(OPERATIONAL_OVERLAP, 0.0, 0.9, "", "share of an operational window the next "
                                         "one repeats", read_only=True),
    "input_timeout_s": ParameterSpec(1.0, 0.01, 3600.0, "s", "no sensor samples for this long: STALE"),
    "model_file": ParameterSpec("", description="model whose nominal features normalise the features; empty: the "
                                "shipped model", read_only=True),
    "evidence_keep_s": ParameterSpec(45.0, 0.0, 300.0, "s", "the raw sensor blocks kept this long for the monitor's "
                                     "evidence files (~/evidence_blocks); it covers the monitor's evidence_pre_s plus "
                                     "evidence_post_s and 30 s of merged alarms; 0: none kept"),
}
NAN_FEATURES = (math.nan,) * N_FEATURES


def _time_msg(nanoseconds: int) -> TimeMsg:
    """builtin_interfaces/Time of a stamp, negative ones included (rclpy.time.Time refuses them)."""
    sec, nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return TimeMsg(sec=max(-2**31, min(2**31 - 1, sec)), nanosec=nanosec)


def _float64s(values: np.ndarray) -> array.array:
    """A float64[] field value: rclpy copies an array.array at once, a numpy array sample by sample."""
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).tobytes())


def _uint32s(values: np.ndarray) -> array.array:
    return array.array("I", np.ascontiguousarray(values, dtype=np.uint32).tobytes())


class FeatureNode(Node):
    """Subscribes command, jack_position, spool_position; publishes features and /diagnostics."""

    def __init__(self, **node_kwargs):
        super().__init__("feature_node", **node_kwargs)
        values = declare_table(self, PARAMETERS)
        self.input_timeout_s = values["input_timeout_s"]
        # the blocks' bytes as received, for the monitor's evidence: a deque append per block
        self.evidence_blocks = EvidenceRing(values["evidence_keep_s"])
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.parameter_changes = ChangeCounter(self, PARAMETERS)

        window_s, pre_step_s = values["window_s"], values["pre_step_s"]
        self.windower = node_windower(window_s, pre_step_s, values["min_step_m"], values["end_stop_margin_m"])
        self.aligner = node_aligner(SENSOR_TOPICS, window_s, pre_step_s)
        self.operational, self.operational_problem = None, ""
        if values["operational_window_s"] > 0:
            self.operational_problem = check_operational(values["operational_window_s"], values["operational_overlap"])
            if self.operational_problem:
                self.get_logger().error(f"no operational windows: {self.operational_problem}")
            else:
                self.operational = node_operational_windower(values["operational_window_s"],
                                                             values["operational_overlap"], values["min_step_m"],
                                                             values["end_stop_margin_m"])
        self.nominal, self.normalisation = self._load_nominal(resolve_model_path(values["model_file"]))

        self.actuator = actuator_name(self)
        self.features_publisher = self.create_publisher(StepFeatures, FEATURES, FEATURES_QOS)
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        # raw: the blocks are read straight from their bytes into numpy (sample_block_wire), which
        # costs a sixteenth of rclpy's conversion to a Python message
        for topic in SENSOR_TOPICS:
            self.create_subscription(SampleBlock, topic, partial(self.on_serialized_block, topic), SENSOR_QOS,
                                     raw=True)
        self.create_service(EvidenceBlocks, "~/evidence_blocks", self._on_evidence_blocks)

        self._block_period_ns = 0
        self.windows_published = 0         # of both kinds: the next window's index
        self.operational_published = 0
        self.operational_invalid = 0
        self.windows_valid = 0
        self.windows_invalid = 0
        self.windows_repaired = 0
        self.windows_unrepairable = 0
        self.samples_filled = 0
        self.spikes_replaced = 0
        self.callback_errors = 0
        self.last_invalid_reason = ""
        self._last_block_monotonic: float | None = None
        self._started_monotonic = time.monotonic()
        self._recent_problems = RecentCounts(PROBLEM_MEMORY_S, self._started_monotonic, self._problem_counts())
        self.diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self.publish_diagnostics,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _load_nominal(self, path: str) -> tuple[np.ndarray | None, str]:
        """Nominal features from the model file; None (normalised published as NaN) if unusable."""
        try:
            _, metadata = load_model(path, expected_feature_names=FEATURE_NAMES)
            nominal = np.asarray(metadata["nominal_features"], dtype=float)
            if nominal.shape != (N_FEATURES,) or not np.all(np.isfinite(nominal)) or np.any(nominal == 0):
                raise ModelFileError(f"model file {path!r}: nominal_features unusable: {nominal.tolist()}")
        except (ModelFileError, KeyError, TypeError, ValueError) as error:
            self.get_logger().error(f"normalised features will be NaN: {error}")
            return None, f"unavailable: {error}"
        return nominal, f"model {metadata['model_id']} ({path})"

    def _apply_parameters(self, parameters) -> None:
        for p in parameters:
            if p.name == "input_timeout_s":
                self.input_timeout_s = p.value
            elif p.name == "evidence_keep_s":
                self.evidence_blocks.set_keep(p.value)
                if p.value == 0:
                    self.evidence_blocks.clear()

    def _on_evidence_blocks(self, request, response):
        """The kept blocks of a span, for the monitor's evidence file."""
        packed = pack_blocks(self.evidence_blocks, SENSOR_TOPICS, request.from_ns, request.to_ns,
                             self._block_period_ns)
        response.streams, response.stamps_ns, response.sizes = packed.streams, packed.stamps_ns, packed.sizes
        response.data, response.message = packed.data, packed.message
        return response

    # ---- input -------------------------------------------------------------------------------

    def on_serialized_block(self, stream: str, data: bytes) -> None:
        """The subscription callback of the three sensor topics: one serialised SampleBlock."""
        try:
            fields = parse_sample_block(data)
        except WireError as error:
            self._last_block_monotonic = time.monotonic()
            self.aligner.refuse_malformed(f"{stream} block: {error}")
            self.get_logger().warning(f"{stream} block not read: {error}", throttle_duration_sec=5.0)
            return
        if self.evidence_blocks.keep_ns > 0:
            self.evidence_blocks.add(stream, fields.stamp_ns, data)
            self._block_period_ns = int(fields.values_m.size * fields.sample_period_s * 1e9) \
                if math.isfinite(fields.sample_period_s) else 0
        self.take_block(stream, *fields)

    def on_block(self, stream: str, msg: SampleBlock) -> None:
        """One SampleBlock message of a sensor topic (as rclpy delivers a message object)."""
        stamp = msg.header.stamp
        self.take_block(stream, msg.first_sample_index, msg.sample_period_s,
                        stamp.sec * 1_000_000_000 + stamp.nanosec, msg.values_m)

    def take_block(self, stream: str, first_sample_index, sample_period_s, stamp_ns, values_m) -> None:
        self._last_block_monotonic = time.monotonic()
        try:
            events = self.aligner.push(stream, first_sample_index, sample_period_s, stamp_ns, values_m)
            if events:
                for window in feed_windower(events, self.windower):
                    self._publish(window)
                if self.operational is not None:
                    for window in feed_windower(events, self.operational):
                        self._publish_operational(window)
        except Exception as error:  # survive anything on the inputs: count, log, go on
            self.callback_errors += 1
            self.get_logger().error(f"{stream} block {first_sample_index} not processed: "
                                    f"{type(error).__name__}: {error}", throttle_duration_sec=5.0)


    def _publish(self, window: Window) -> None:
        closed = self.get_clock().now()     # the window is complete now: latency counts from here
        msg = StepFeatures(window_index=self.windows_published % 2**32, step_from_m=window.step_from_m,
                           step_amplitude_m=window.step_m, direction=window.direction,
                           sample_period_s=window.sample_period_s)
        msg.window_start = _time_msg(self.aligner.stamp_ns(window.start_time_s))
        msg.window_end = _time_msg(self.aligner.stamp_ns(window.end_time_s))
        raw, reason = window_features(window)
        msg.valid = not reason
        msg.invalid_reason = reason
        for name, value in zip(FEATURE_NAMES, raw):
            setattr(msg, name, float(value))
        if msg.valid:
            if self.nominal is not None:
                msg.normalised = normalise(raw, self.nominal)
            else:
                msg.normalised = NAN_FEATURES
            repair = window.repair
            msg.pre_step_samples = window.pre_step_samples
            msg.jack_m = _float64s(np.concatenate((window.pre_step_jack_m, window.jack_m)))
            msg.spool_m = _float64s(np.concatenate((window.pre_step_spool_m, window.spool_m)))
            msg.samples_filled, msg.spikes_replaced = repair.filled, repair.spikes
            if repair.repaired:
                msg.jack_repaired = _uint32s(repair.jack_indices)
                msg.spool_repaired = _uint32s(repair.spool_indices)
        else:
            msg.normalised = NAN_FEATURES
        msg.header.stamp = closed.to_msg()
        self.features_publisher.publish(msg)
        self._count(window, msg.valid, reason)

    def _publish_operational(self, window: OperationalWindow) -> None:
        closed = self.get_clock().now()
        msg = StepFeatures(window_kind=StepFeatures.WINDOW_OPERATIONAL, window_index=self.windows_published % 2**32,
                           sample_period_s=window.sample_period_s, valid=window.valid, invalid_reason=window.reason)
        msg.window_start = _time_msg(self.aligner.stamp_ns(window.start_time_s))
        msg.window_end = _time_msg(self.aligner.stamp_ns(window.end_time_s))
        for name in FEATURE_NAMES:
            setattr(msg, name, math.nan)
        msg.normalised = NAN_FEATURES
        if window.valid:
            msg.command_m = _float64s(window.command_m)
            msg.jack_m = _float64s(window.jack_m)
            msg.spool_m = _float64s(window.spool_m)
        msg.header.stamp = closed.to_msg()
        self.features_publisher.publish(msg)
        self.windows_published += 1
        self.operational_published += 1
        if not window.valid:
            self.operational_invalid += 1
            self.last_invalid_reason = window.reason

    def _count(self, window: Window, valid: bool, reason: str) -> None:
        self.windows_published += 1
        if valid:
            self.windows_valid += 1
            if window.repair.repaired:
                self.windows_repaired += 1
                self.samples_filled += window.repair.filled
                self.spikes_replaced += window.repair.spikes
        else:
            self.windows_invalid += 1
            self.last_invalid_reason = reason
            if window.repair.refused:
                self.windows_unrepairable += 1

    # ---- diagnostics -------------------------------------------------------------------------

    def _problem_counts(self) -> dict:
        c = self.aligner.counters
        counts = {name: getattr(c, name) for name in c.PROBLEMS}
        counts["spikes_replaced"] = getattr(self, "spikes_replaced", 0)
        counts["callback_errors"] = getattr(self, "callback_errors", 0)
        return counts

    def status(self):
        now = time.monotonic()
        aligner = self.aligner
        values = dict(aligner.counters.as_dict())
        values.update({"blocks_refused": aligner.counters.refused(), "last_refusal": aligner.last_refusal,
                       "callback_errors": self.callback_errors, "windows_published": self.windows_published,
                       "refused_parameter_changes": self.parameter_changes.refused,
                       "windows_valid": self.windows_valid, "windows_invalid": self.windows_invalid,
                       "windows_repaired": self.windows_repaired, "windows_unrepairable": self.windows_unrepairable,
                       "samples_filled": self.samples_filled, "spikes_replaced": self.spikes_replaced,
                       "last_invalid_reason": self.last_invalid_reason,
                       "operational_windows": (f"{self.operational.window_s:g} s, overlap {self.operational.overlap:g}"
                                               if self.operational is not None else
                                               f"none: {self.operational_problem}" if self.operational_problem
                                               else "none"),
                       "operational_published": self.operational_published,
                       "operational_invalid": self.operational_invalid,
                       "operational_skipped_steps": self.operational.skipped_steps if self.operational else 0,
                       "sample_period_s": aligner.period, "normalisation": self.normalisation,
                       "buffered_blocks": sum(aligner.buffered_blocks().values()),
                       "buffered_samples": aligner.buffered_samples, "held_blocks": aligner.held_blocks,
                       "max_buffered_samples": aligner.max_buffered_samples,
                       "max_block_samples": aligner.max_block_samples})
        unusable = "" if self.nominal is not None else f"normalised features are NaN: model {self.normalisation}"
        if self.operational_problem:
            unusable = "; ".join(filter(None, (unusable, f"no operational windows: {self.operational_problem}")))
        report = sensor_input_status(now_s=now, started_s=self._started_monotonic,
                                     last_block_s=self._last_block_monotonic,
                                     input_timeout_s=self.input_timeout_s,
                                     recent_problems=self._recent_problems.update(now, self._problem_counts()),
                                     memory_s=PROBLEM_MEMORY_S, values=values, output_problem=unusable)
        name = status_name(f"{self.actuator}/feature_node" if self.actuator else "feature_node", "sensor input")
        return diagnostic_status(report, name, self.actuator)

    def on_diagnostics_period(self) -> list:
        """The statuses to publish this diagnostics period (ehafdi_common.diagnostics.share_diagnostics)."""
        return [self.status()]

    def publish_diagnostics(self) -> None:
        if not publish_statuses(self, self.diagnostics_publisher, self.on_diagnostics_period()):
            self.callback_errors += 1


def main(args=None) -> int:
    return spin(FeatureNode, args)


if __name__ == "__main__":
    sys.exit(main())
