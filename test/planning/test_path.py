"""The typed path: state labels and their text, and the saved-path file form (`ManipulationPath`'s
JSON), which round-trips exactly and refuses a malformed file with an error naming the waypoint or
step."""

from __future__ import annotations

import copy
import json
import re

import numpy as np
import pytest

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.planning.api import PlanRequest, plan
from demo_planner_ros.planning.graph import ConstraintGraph, StateLabel
from demo_planner_ros.planning.path import ManipulationPath, Step
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


def test_every_state_label_reads_back_from_its_text():
    graph = ConstraintGraph(Scene(load_task("shelf_2"), "panda", 0))
    labels = [s.label for s in graph.states]
    assert len(set(labels)) == len(labels)     # the text names one state
    for state, label in zip(graph.states, labels):
        assert StateLabel.parse(str(label)) == label
        assert label.is_grasp == state.is_grasp and label.step == state.step
        if state.is_grasp:
            assert (label.object_id, label.handle) == (state.grasp.object_id, state.grasp.handle.name)
    assert str(graph.start_state.label) == "placement_0"
    assert str(graph.grasps[1][0].label).startswith("grasp_1:mustard_bottle/")
    # The handle takes everything after the first '/'.
    assert StateLabel.parse("grasp_3:box/top/left") == StateLabel(3, "box", "top/left")


@pytest.mark.parametrize("text", ["placement_", "placement_1x", "grasp_0:box", "grasp_0:/top", "grasp_a:box/top",
                                  "free", "", None, 3])
def test_a_malformed_state_label_is_refused(text):
    with pytest.raises(ValueError, match="neither placement_<step> nor grasp_<step>:<object>/<handle>"):
        StateLabel.parse(text)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    outcome = plan(PlanRequest("shelf_1", "panda", 0, planner="keypoint", seed=1, max_planning_time=30))
    assert outcome.success, outcome.message
    out = tmp_path_factory.mktemp("path") / "path.json"
    outcome.path.save(out)
    return outcome, out


def test_the_saved_path_reads_back_exactly(saved, tmp_path):
    outcome, file = saved
    path = ManipulationPath.load(file)
    again = tmp_path / "again.json"
    path.save(again)
    assert again.read_bytes() == file.read_bytes()
    assert np.array_equal(path.configurations(), outcome.path.configurations())
    assert [w.state for w in path.waypoints] == [w.state for w in outcome.path.waypoints]
    assert path.steps == outcome.steps and all(isinstance(s, Step) for s in path.steps)
    # Frozen: a waypoint's arrays cannot be changed in place.
    with pytest.raises(ValueError, match="read-only"):
        path.waypoints[0].q[0] = 1.0
    # The file keeps the format every earlier release wrote.
    data = json.loads(file.read_text())
    assert set(data["waypoints"][0]) == {"q", "objects", "state", "held"}
    assert set(data["steps"][0]) == {"action", "object_id", "handle", "first_point", "last_point"}
    held = next(w for w in data["waypoints"] if w["held"] is not None)
    assert held["state"].startswith("grasp_0:") and held["held"] == outcome.path.object_ids[0]


def _break_held(d):
    k = next(k for k, w in enumerate(d["waypoints"]) if w["held"] is not None)
    d["waypoints"][k]["held"] = None
    return f"waypoint {k}: held None disagrees with state"


@pytest.mark.parametrize("tamper", [
    lambda d: d["waypoints"][4].pop("objects") and "waypoint 4: needs the keys q, objects, state, held",
    lambda d: d["waypoints"][2].update(state="grasp_0") or "waypoint 2: state label 'grasp_0' is neither",
    lambda d: d["waypoints"][3].update(q="fast") or "waypoint 3: q and objects must be numbers",
    _break_held,
    lambda d: d["steps"][1].update(action="jump") or "step 1: action 'jump' is none of transit",
    lambda d: d["steps"][0].update(last_point=-2) or "step 0: first_point and last_point must be indices",
    lambda d: d.pop("steps") and "missing keys steps",
], ids=["keys", "label", "numbers", "held", "action", "index", "steps"])
def test_a_malformed_path_file_is_a_clear_error(saved, tmp_path, capsys, tamper):
    _, file = saved
    data = copy.deepcopy(json.loads(file.read_text()))
    expected = tamper(data)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=re.escape(expected)) as refused:
        ManipulationPath.load(bad)
    assert str(bad) in str(refused.value)
    assert cli_main(["validate", str(bad)]) == 2      # bad input, not an invalid path
    assert expected in capsys.readouterr().err
