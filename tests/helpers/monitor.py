"""A monitor node fed by a test node on one executor, and the StepFeatures messages it is fed."""
import tempfile
import time

import numpy as np

from helpers.ros import spin_until


def features_message(item, index, *, valid=True, reason="", step_m=None):
    """A StepFeatures message of a (raw features, window) pair, as the feature node publishes it."""
    from builtin_interfaces.msg import Time

    from ehafdi_monitor.core.windows.features import FEATURE_NAMES
    from ehafdi_msgs.msg import StepFeatures

    raw, window = item
    step_m = window.step_m if step_m is None else step_m
    msg = StepFeatures(window_index=index, step_from_m=window.step_from_m, step_amplitude_m=step_m,
                       direction=1 if step_m > 0 else -1, valid=valid, invalid_reason=reason)
    end_ns = time.time_ns() - 50_000_000          # the window closed 50 ms ago: current
    msg.window_start = Time(sec=(end_ns - 200_000_000) // 10**9, nanosec=(end_ns - 200_000_000) % 10**9)
    msg.window_end = Time(sec=end_ns // 10**9, nanosec=end_ns % 10**9)
    for name, value in zip(FEATURE_NAMES, raw):
        setattr(msg, name, float(value))
    msg.normalised = np.full(7, np.nan)   # the monitor normalises the raw fields itself
    msg.sample_period_s = window.sample_period_s
    msg.pre_step_samples = window.pre_step_samples
    msg.jack_m = np.concatenate([window.pre_step_jack_m, window.jack_m]).tolist()
    msg.spool_m = np.concatenate([window.pre_step_spool_m, window.spool_m]).tolist()
    return msg


class Harness:
    """A monitor node in namespace eha and a test node feeding it features, on one executor. Its
    history is a folder of its own unless history_dir is given: a unit another test commissioned
    is not this one's."""

    def __init__(self, context, model_path, **parameters):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        from ehafdi_common.contract import FEATURES_QOS, HEALTH_QOS
        from ehafdi_monitor.nodes.monitor_node import MonitorNode
        from ehafdi_msgs.msg import Health, StepFeatures

        parameters.setdefault("history_dir", tempfile.mkdtemp(prefix="ehafdi-monitor-harness-"))
        overrides = [Parameter("model_file", value=str(model_path))]
        overrides += [Parameter(k, value=v) for k, v in parameters.items()]
        self.monitor = MonitorNode(context=context, namespace="eha", parameter_overrides=overrides)
        self.tester = Node("monitor_tester", namespace="eha", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        for node in (self.monitor, self.tester):
            self.executor.add_node(node)
        self.health, self.diagnostics = [], []
        self.features = self.tester.create_publisher(StepFeatures, "features", FEATURES_QOS)
        self.tester.create_subscription(Health, "health", self.health.append, HEALTH_QOS)
        self.tester.create_subscription(DiagnosticArray, "/diagnostics",
                                        lambda m: self.diagnostics.extend(m.status), 10)
        assert spin_until(self.executor, lambda: self.features.get_subscription_count() > 0
                          and self.monitor.health_publisher.get_subscription_count() > 0)

    def send(self, msg):
        self.features.publish(msg)

    def last_status(self):
        mine = [s for s in self.diagnostics if s.name == "eha: EHA health"]
        return mine[-1] if mine else None

    def close(self):
        self.executor.shutdown()
        self.monitor.destroy_node()
        self.tester.destroy_node()


def operational_message(window, index):
    """A StepFeatures message of an operational window (core.windows.operational), as the feature
    node publishes it: stamped as if it had closed 50 ms ago."""
    from builtin_interfaces.msg import Time

    from ehafdi_msgs.msg import StepFeatures

    msg = StepFeatures(window_kind=StepFeatures.WINDOW_OPERATIONAL, window_index=index, valid=window.valid,
                       invalid_reason=window.reason, sample_period_s=window.sample_period_s)
    end_ns = time.time_ns() - 50_000_000
    start_ns = end_ns - int(round((window.command_m.size - 1) * window.sample_period_s * 1e9))
    msg.window_start = Time(sec=start_ns // 10**9, nanosec=start_ns % 10**9)
    msg.window_end = Time(sec=end_ns // 10**9, nanosec=end_ns % 10**9)
    msg.normalised = np.full(7, np.nan)
    if window.valid:
        msg.command_m, msg.jack_m, msg.spool_m = (v.tolist() for v in (window.command_m, window.jack_m, window.spool_m))
    return msg
