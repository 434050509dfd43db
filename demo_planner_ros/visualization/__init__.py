"""The plan in 3-D: one self-contained HTML page (meshcat's three.js viewer) that plays a saved path.

ROS-free: `demo-planner view`, `plan --view`, `report` and the planner node's `view_dir` all call
`plan_page.write_plan_page`.
"""
