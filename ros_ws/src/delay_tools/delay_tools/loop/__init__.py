"""The loop without ROS: delay line, channel models, scenarios, the offline simulator."""
