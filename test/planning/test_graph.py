"""The constraint graph names each placement for what it is to its object."""

from __future__ import annotations

from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


def test_a_placement_equal_to_the_task_start_or_goal_of_its_object_is_named_start_or_goal():
    """gtamp_shelf_2 picks the cracker box, the mustard bottle, then the bleach: at stage 1 the
    bottle still stands where it started (its start, not an intermediate placement) and the cracker
    box is at its goal. Only the tunnel's placement inside the passage is intermediate."""
    scene = Scene(load_task("gtamp_shelf_2"), "ur5", 0)
    graph = ConstraintGraph(scene, list(scene.task.sequence))
    assert graph.placement_name(1, "mustard_bottle") == "start placement (stage 1)"
    assert graph.placement_name(1, "cracker_box") == "goal placement (stage 1)"
    assert graph.placement_name(2, "mustard_bottle") == "goal placement (stage 2)"
    assert graph.placement_name(0, "bleach_cleanser") == "start placement (stage 0)"
    assert graph.placement_name(3, "bleach_cleanser") == "goal placement (stage 3)"

    tunnel = Scene(load_task("gtamp_tunnel_0"), "ur5", 0)
    graph = ConstraintGraph(tunnel, list(tunnel.task.sequence))
    box = tunnel.object_ids[0]
    assert [graph.placement_name(k, box).split(" (")[0] for k in range(tunnel.num_stages)] == [
        "start placement", "intermediate placement", "goal placement"]
