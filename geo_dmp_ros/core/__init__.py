"""ROS-free, simulator-free skill core: numpy and scipy only."""
