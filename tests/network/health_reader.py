"""The health reader of the third computer: what it hears, one JSON line per message, on stdout.

    python health_reader.py ACTUATOR [ACTUATOR ...]

Per actuator its features (each window: valid, or refused with the reason) and its health; every
"<actuator>: EHA health" status of /diagnostics; every /fleet_health. "t" is the wall time of
arrival (the namespaces share the host's clock, so it compares with the stamps). Stops on SIGINT
or SIGTERM.
"""

from __future__ import annotations

import json
import signal
import sys
import time


def main(actuators) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from ehafdi_common.contract import FEATURES, FEATURES_QOS, FLEET_HEALTH, FLEET_HEALTH_QOS, HEALTH, HEALTH_QOS
    from ehafdi_msgs.msg import FleetHealth, Health, StepFeatures

    stop = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.append(True))
    node = Node("crew_health_reader")
    stamp = lambda t: t.sec + t.nanosec * 1e-9  # noqa: E731

    def emit(kind, **fields):
        print(json.dumps({"kind": kind, "t": time.time(), **fields}), flush=True)

    def on_features(name, m):
        emit("features", actuator=name, window=m.window_index, valid=m.valid, reason=m.invalid_reason,
             closed=stamp(m.header.stamp), start=stamp(m.window_start))

    def on_health(name, m):
        emit("health", actuator=name, window=m.window_index, current=m.current, verdict=int(m.verdict),
             levels=[m.clogging.level, m.gain_loss.level], published=stamp(m.header.stamp),
             start=stamp(m.window_start))

    def on_diagnostics(m):
        for s in m.status:
            if s.name == f"{s.hardware_id}: EHA health":
                emit("status", actuator=s.hardware_id, level=s.level[0] if isinstance(s.level, bytes) else s.level,
                     message=s.message)

    def on_fleet(m):
        emit("fleet", counts=[m.ok, m.warn, m.error, m.stale], worst=m.worst_actuator, worst_status=m.worst_status)

    for name in actuators:
        node.create_subscription(StepFeatures, f"/{name}/{FEATURES}", lambda m, n=name: on_features(n, m),
                                 FEATURES_QOS)
        node.create_subscription(Health, f"/{name}/{HEALTH}", lambda m, n=name: on_health(n, m), HEALTH_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 100)
    node.create_subscription(FleetHealth, FLEET_HEALTH, on_fleet, FLEET_HEALTH_QOS)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    emit("ready")
    while not stop and rclpy.ok():
        executor.spin_once(timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
