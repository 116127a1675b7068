"""EHA fault detection and identification: features, NN cascade, training and ROS nodes."""
