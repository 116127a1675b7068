"""EHA physics: parameters, faults, fixed-step model and step tests (no rclpy)."""
