"""CoSAM² manipulation planner (paper §3): feasibility, planning and the planner node."""
