"""The ROS layer: the lifecycle planner node, its parameters, scheduler, worker, reporting and tracks."""
