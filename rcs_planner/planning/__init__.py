"""Planning: scenes of moving discs to core problems, plans, risk and budgets (no ROS)."""
