"""ROS 2 feature node: aligns the three sensor streams, cuts step windows, publishes their features.

Thin wrapper: alignment is ehafdi_monitor.alignment, windows and features are .windowing and
.features, the nominal features (normalisation) come from the model file's metadata.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from functools import partial

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ehafdi_msgs.msg import SampleBlock, StepFeatures
from ehafdi_sim.parameters import EhaParameters
from ehafdi_sim.node_runner import publish_status, spin
from ehafdi_sim.topics import DIAGNOSTICS, FEATURES, FEATURES_QOS, SENSOR_QOS, SENSOR_TOPICS

from .alignment import StreamAligner, feed_windower
from .features import FEATURE_NAMES, N_FEATURES, InvalidWindowError, normalise
from .model_file import ModelFileError, load_model
from .monitor_node import DIAGNOSTICS_PERIOD_S, DIAGNOSTICS_QOS, actuator_name, resolve_model_path
from .windowing import MIN_STEP_M, WINDOW_S, StepWindower, Window, features_of_window

END_STOP_MARGIN_M = 1e-3     # a window is invalid once the jack comes this close to its end stop
PROBLEM_MEMORY_S = 5.0       # input problems keep the status at WARN this long


def _range(low, high, description, read_only=True) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=read_only,
                               floating_point_range=[FloatingPointRange(from_value=low, to_value=high)])


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _time_msg(nanoseconds: int) -> TimeMsg:
    """builtin_interfaces/Time of a stamp, negative ones included (rclpy.time.Time refuses them)."""
    sec, nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return TimeMsg(sec=max(-2**31, min(2**31 - 1, sec)), nanosec=nanosec)


class FeatureNode(Node):
    """Subscribes command, jack_position, spool_position; publishes features and /diagnostics."""

    def __init__(self, **node_kwargs):
        super().__init__("feature_node", **node_kwargs)
        declare = lambda name, default, descriptor: self.declare_parameter(name, default, descriptor).value  # noqa
        window_s = declare("window_s", WINDOW_S, _range(0.01, 10.0, "response window after a step [s]"))
        min_step_m = declare("min_step_m", MIN_STEP_M,
                             _range(1e-6, 0.1, "smallest command change taken as a step test [m]"))
        margin_m = declare("end_stop_margin_m", END_STOP_MARGIN_M,
                           _range(0.0, 0.05, "window invalid when the jack comes this close to an end stop [m]"))
        self.input_timeout_s = declare("input_timeout_s", 1.0,
                                       _range(0.01, 3600.0, "no sensor samples for this long: STALE", False))
        model_parameter = declare("model_file", "", ParameterDescriptor(
            description="trained cascade whose nominal features normalise the features; empty: the "
                        "shipped model", read_only=True))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.aligner = StreamAligner(SENSOR_TOPICS)
        self.windower = StepWindower(window_s=window_s, min_step_m=min_step_m,
                                     max_position_m=EhaParameters().jack_max_m - margin_m)
        self.nominal, self.normalisation = self._load_nominal(resolve_model_path(model_parameter))

        self.actuator = actuator_name(self)
        self.features_publisher = self.create_publisher(StepFeatures, FEATURES, FEATURES_QOS)
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        for topic in SENSOR_TOPICS:
            self.create_subscription(SampleBlock, topic, partial(self._on_block, topic), SENSOR_QOS)

        self.windows_published = 0
        self.windows_valid = 0
        self.windows_invalid = 0
        self.callback_errors = 0
        self.last_invalid_reason = ""
        self._last_block_monotonic: float | None = None
        self._started_monotonic = time.monotonic()
        self._problem_history = deque([(self._started_monotonic, self._problem_counts())])
        self.timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self.publish_diagnostics,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _load_nominal(self, path: str) -> tuple[np.ndarray | None, str]:
        """Nominal features from the model file; None (normalised published as NaN) if unusable."""
        try:
            if not path:
                raise ModelFileError("no model_file given and the ehafdi_monitor share directory was not found")
            _, metadata = load_model(path, expected_feature_names=FEATURE_NAMES)
            nominal = np.asarray(metadata["nominal_features"], dtype=float)
            if nominal.shape != (N_FEATURES,) or not np.all(np.isfinite(nominal)) or np.any(nominal == 0):
                raise ModelFileError(f"model file {path!r}: nominal_features unusable: {nominal.tolist()}")
        except ModelFileError as error:
            self.get_logger().error(f"normalised features will be NaN: {error}")
            return None, f"unavailable: {error}"
        return nominal, f"model {metadata['model_id']} ({path})"

    def _on_set_parameters(self, parameters):
        for p in parameters:
            if p.name == "input_timeout_s":
                self.input_timeout_s = p.value
        return SetParametersResult(successful=True)

    # ---- input -------------------------------------------------------------------------------

    def _on_block(self, stream: str, msg: SampleBlock) -> None:
        try:
            self._last_block_monotonic = time.monotonic()
            events = self.aligner.push(stream, msg.first_sample_index, msg.sample_period_s,
                                       _stamp_ns(msg.header.stamp), msg.values_m)
            for window in feed_windower(events, self.windower):
                self._publish(window)
        except Exception as error:  # survive anything on the inputs: count, log, go on
            self.callback_errors += 1
            self.get_logger().error(f"{stream} block {msg.first_sample_index} not processed: "
                                    f"{type(error).__name__}: {error}", throttle_duration_sec=5.0)

    def _publish(self, window: Window) -> None:
        closed = self.get_clock().now()     # the window is complete now: latency counts from here
        msg = StepFeatures(window_index=window.index % 2**32, step_from_m=window.step_from_m,
                           step_amplitude_m=window.step_m, direction=window.direction)
        msg.window_start = _time_msg(self.aligner.stamp_ns(window.start_time_s))
        msg.window_end = _time_msg(self.aligner.stamp_ns(window.end_time_s))
        raw = np.full(N_FEATURES, math.nan)
        reason = ""
        try:
            raw = features_of_window(window)
        except InvalidWindowError as error:
            reason = str(error) or "invalid window"
        except Exception as error:  # a window the estimators choke on is invalid, not fatal
            reason = f"feature extraction failed: {type(error).__name__}: {error}"
        msg.valid = not reason
        msg.invalid_reason = reason
        for name, value in zip(FEATURE_NAMES, raw):
            setattr(msg, name, float(value))
        msg.normalised = (normalise(raw, self.nominal) if self.nominal is not None and msg.valid
                          else np.full(N_FEATURES, math.nan))
        msg.header.stamp = closed.to_msg()
        self.features_publisher.publish(msg)
        self.windows_published += 1
        if msg.valid:
            self.windows_valid += 1
        else:
            self.windows_invalid += 1
            self.last_invalid_reason = reason

    # ---- diagnostics -------------------------------------------------------------------------

    def _problem_counts(self) -> dict:
        c = self.aligner.counters
        counts = {name: getattr(c, name) for name in c.PROBLEMS}
        counts["callback_errors"] = getattr(self, "callback_errors", 0)
        return counts

    def status(self) -> DiagnosticStatus:
        now = time.monotonic()
        counts = self._problem_counts()
        history = self._problem_history
        history.append((now, counts))
        while len(history) > 1 and history[1][0] <= now - PROBLEM_MEMORY_S:
            history.popleft()
        recent = {k: v - history[0][1].get(k, 0) for k, v in counts.items() if v != history[0][1].get(k, 0)}
        since = None if self._last_block_monotonic is None else now - self._last_block_monotonic
        if since is None:
            level = DiagnosticStatus.STALE
            message = f"no sensor samples received yet ({now - self._started_monotonic:.1f} s since start)"
        elif since > self.input_timeout_s:
            level = DiagnosticStatus.STALE
            message = f"no sensor samples for {since:.1f} s (timeout {self.input_timeout_s:g} s)"
        elif recent:
            level = DiagnosticStatus.WARN
            message = (f"input problems in the last {PROBLEM_MEMORY_S:g} s: "
                       + ", ".join(f"{k} +{v}" for k, v in recent.items()))
        else:
            level = DiagnosticStatus.OK
            message = "sensor input OK"
        values = dict(self.aligner.counters.as_dict())
        values.update({"callback_errors": self.callback_errors, "windows_published": self.windows_published,
                       "windows_valid": self.windows_valid, "windows_invalid": self.windows_invalid,
                       "last_invalid_reason": self.last_invalid_reason,
                       "sample_period_s": self.aligner.period, "normalisation": self.normalisation,
                       "buffered_blocks": sum(self.aligner.buffered_blocks().values())})
        name = f"{self.actuator}/feature_node: sensor input" if self.actuator else "feature_node: sensor input"
        return DiagnosticStatus(level=level, name=name, message=message, hardware_id=self.actuator,
                                values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])

    def publish_diagnostics(self) -> None:
        if not publish_status(self, self.diagnostics_publisher, self.status()):
            self.callback_errors += 1


def main(args=None) -> int:
    return spin(FeatureNode, args)


if __name__ == "__main__":
    sys.exit(main())
