# The EHA-FDI node set in the ros:jazzy based image. From the repository root:
#   docker compose -f docker/compose.yaml up --build
#   docker compose -f docker/compose.yaml exec eha-fdi ros2 topic echo /eha/health
services:
  eha-fdi:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: ehafdi:jazzy
    command: ros2 launch ehafdi_monitor eha_fdi.launch.py
    environment:
      ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
    # host networking and IPC so that ROS tools on the host (and Fast DDS shared memory) see the topics
    network_mode: host
    ipc: host

  # One service per node instead of the launch file: comment out eha-fdi above and uncomment these.
  # simulator:
  #   image: ehafdi:jazzy
  #   command: ros2 run ehafdi_sim simulator_node --ros-args -r __ns:=/eha
  #   environment: {ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"}
  #   network_mode: host
  #   ipc: host
  # feature-node:
  #   image: ehafdi:jazzy
  #   command: ros2 run ehafdi_monitor feature_node --ros-args -r __ns:=/eha
  #   environment: {ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"}
  #   network_mode: host
  #   ipc: host
  # monitor-node:
  #   image: ehafdi:jazzy
  #   command: ros2 run ehafdi_monitor monitor_node --ros-args -r __ns:=/eha
  #   environment: {ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"}
  #   network_mode: host
  #   ipc: host
