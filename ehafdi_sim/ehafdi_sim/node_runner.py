"""Plumbing shared by the node executables: spinning one node, publishing its diagnostics."""

from __future__ import annotations

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException


def spin(make_node, args=None) -> int:
    """main() of a node executable: build it, spin until Ctrl-C or shutdown, clean up."""
    rclpy.init(args=args)
    try:
        node = make_node()
    except Exception as error:  # noqa: BLE001 - e.g. a missing model file: say why, exit non-zero
        rclpy.logging.get_logger("ehafdi").error(f"cannot start: {error}")
        rclpy.try_shutdown()
        return 1
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def publish_status(node, publisher, status) -> bool:
    """Publish one DiagnosticStatus; a failure is logged, never raised out of a callback."""
    try:
        array = DiagnosticArray(status=[status])
        array.header.stamp = node.get_clock().now().to_msg()
        publisher.publish(array)
        return True
    except Exception as error:  # noqa: BLE001
        node.get_logger().error(f"diagnostics not published: {type(error).__name__}: {error}",
                                throttle_duration_sec=5.0)
        return False
