"""Topic names and QoS profiles shared by the EHA-FDI nodes (architecture.md §3)."""

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

COMMAND = "command"
JACK_POSITION = "jack_position"
SPOOL_POSITION = "spool_position"
SENSOR_TOPICS = (COMMAND, JACK_POSITION, SPOOL_POSITION)
POSITION_COMMAND = "position_command"
FEATURES = "features"
HEALTH = "health"
DIAGNOSTICS = "/diagnostics"

# 5 s of 10 ms sample blocks: the feature node may stall briefly without losing samples.
SENSOR_QOS = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
FEATURES_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# Late joiners get the last health state.
HEALTH_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
