# generated scripts of ehafdi_monitor (ehafdi-* tools) live in lib/ehafdi_monitor, where ros2 run expects them
_colcon_prepend_unique_value PATH "$COLCON_CURRENT_PREFIX/lib/ehafdi_monitor"
