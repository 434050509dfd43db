"""demo_planner_ros: plan robot manipulation by following a human demonstration.

The core packages (`geometry`, `scene`, `demonstration`, `planning`, `baselines`, `benchmark`) know
nothing of ROS; `ros` is the thin layer that converts messages and runs the core in a worker thread.
"""

__version__ = "0.1.0"
