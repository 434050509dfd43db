"""The plan page without a browser: what it animates (read back from the page's own meshcat commands),
the front ends that write it (view, plan --view, report), and bad input.

One real shelf_1 plan (keypoint, seed 1: about a second) is shared by the module.
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest
import umsgpack

from demo_planner_ros import cli
from demo_planner_ros.benchmark.job import run_spec
from demo_planner_ros.benchmark.records import RunSpec
from demo_planner_ros.planning.api import PlanRequest, plan
from demo_planner_ros.planning.path import ManipulationPath
from demo_planner_ros.scene.objects import grasp_width
from demo_planner_ros.visualization.plan_page import (
    FINGER_MOTION_S,
    load_path_scene,
    path_timeline,
    write_job_page,
    write_plan_page,
)

BAG = Path(__file__).resolve().parents[2] / "bags" / "shelf_1.mcap"


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    outcome = plan(PlanRequest("shelf_1", planner="keypoint", seed=1, max_planning_time=30))
    assert outcome.success, outcome.message
    out = tmp_path_factory.mktemp("plan") / "shelf_1.json"
    outcome.path.save(out)
    return out


def page_commands(page: Path) -> list[dict]:
    """The meshcat commands a page replays, decoded as the viewer decodes them."""
    text = page.read_text()
    encoded = json.loads(re.search(r"var COMMANDS = (\[.*?\]);", text).group(1))
    return [umsgpack.unpackb(base64.b64decode(c)) for c in encoded]


def clip_of(commands: list[dict], node: str) -> dict[str, dict]:
    animation = next(c for c in commands if c["type"] == "set_animation")
    clip = next(a["clip"] for a in animation["animations"] if a["path"] == node)
    return {t["name"]: t for t in clip["tracks"]}


def test_page_is_one_file_with_the_viewer_and_no_external_reference(solved, tmp_path):
    info = write_plan_page(solved, tmp_path / "plan.html")
    text = info.out.read_text()
    assert info.size_bytes == info.out.stat().st_size and 0.5e6 < info.size_bytes < 5e6
    assert "MeshCat" in text and 'id="play"' in text and 'type="range"' in text
    # Nothing to fetch: no script/link/img element points anywhere (everything is inline).
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)=\"(?!data:)", text)
    commands = page_commands(info.out)
    paths = {c.get("path") for c in commands}
    assert {"/plan/robot/panda_link0_0", "/plan/objects/cracker_box/base_link"} <= paths
    assert any(p.startswith("/plan/scene/table/") for p in paths)
    assert info.mesh_faces < 40_000     # decimated: the Panda's visual meshes alone have 135k faces


def test_held_object_moves_with_the_gripper_and_fingers_close_on_it(solved, tmp_path):
    path = ManipulationPath.load(solved)
    scene = load_path_scene(path)
    timeline = path_timeline(path, scene)
    assert np.all(np.diff(timeline.times) > 0) and timeline.duration > 1.0

    held = [k for k, w in enumerate(path.waypoints) if w.held == "cracker_box"]
    assert len(held) > 5
    grasp = next(s for s in path.steps if s.action == "transfer")
    handle = scene.object_types["cracker_box"].handle(grasp.handle)
    fingers = list(scene.robot.finger_q_indices)
    expected_width = grasp_width(scene.object_types["cracker_box"], handle) / 2
    for k in held:
        np.testing.assert_allclose(timeline.q[k, fingers], expected_width, atol=1e-9)
    free = [k for k, w in enumerate(path.waypoints) if w.held is None]
    np.testing.assert_allclose(timeline.q[free][:, fingers], scene.robot.spec.finger_open)

    # The page's clip of the box: at every held waypoint's time, the pose the gripper holds it at.
    commands = page_commands(write_plan_page(path, tmp_path / "plan.html").out)
    tracks = clip_of(commands, "/plan/objects/cracker_box")
    key_times = np.array([key["time"] for key in tracks[".position"]["keys"]])
    positions = np.array([key["value"] for key in tracks[".position"]["keys"]])
    checked = 0
    for k in held:
        at = np.flatnonzero(np.isclose(key_times, round(timeline.times[k], 4), atol=1e-6))
        if at.size:
            expected = (scene.gripper_pose(timeline.q[k]) * handle.placement.inverse()).translation
            np.testing.assert_allclose(positions[at[0]], expected, atol=2e-4)
            checked += 1
    assert checked > 5
    moved = np.ptp(positions, axis=0).max()
    assert moved > 0.05          # the box really travels on the page

    # A grasp or release takes the fingers' time on the page's clock.
    k = held[0]
    assert timeline.times[k] - timeline.times[k - 1] == pytest.approx(FINGER_MOTION_S)


def test_demonstration_overlay_draws_trajectories_and_key_poses(solved, tmp_path, capsys):
    out = tmp_path / "with_demo.html"
    assert cli.main(["view", str(solved), "--out", str(out), "--demonstration", str(BAG)]) == 0
    assert "wrote" in capsys.readouterr().out
    commands = page_commands(out)
    paths = [c.get("path", "") for c in commands]
    assert "/plan/demonstration/cracker_box/trajectory" in paths
    line = next(c for c in commands if c.get("path") == "/plan/demonstration/cracker_box/trajectory")
    assert line["object"]["object"]["type"] == "Line"
    for action in ("grasp_0", "release_0"):
        assert any(p == f"/plan/demonstration/cracker_box/{action}" and c["type"] == "set_transform"
                   for p, c in zip(paths, commands))
    # The ghost at release stands where the demonstrator let go: near the task's goal placement.
    release = next(c for c in commands if c.get("path") == "/plan/demonstration/cracker_box/release_0"
                   and c["type"] == "set_transform")
    at = np.array(release["matrix"]).reshape(4, 4).T[:3, 3]
    scene = load_path_scene(ManipulationPath.load(solved))
    goal = scene.stages[-1]["cracker_box"].pose.translation
    assert np.linalg.norm(at - goal) < 0.05


def test_plan_view_and_node_helper_write_pages(solved, tmp_path, capsys):
    out = tmp_path / "from_plan.html"
    code = cli.main(["plan", "--task", "shelf_1", "--planner", "keypoint", "--seed", "1", "--max-time", "30",
                     "--view", str(out)])
    assert code == 0 and out.stat().st_size > 0.5e6
    assert f"wrote {out}" in capsys.readouterr().out
    # The node's helper never raises: a missing path or an unwritable folder comes back as a reason.
    page, why = write_job_page(None, tmp_path, "job_1")
    assert page is None and "no path" in why
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    page, why = write_job_page(ManipulationPath.load(solved), blocker / "sub", "job_2")
    assert page is None and why
    page, why = write_job_page(ManipulationPath.load(solved), tmp_path / "views", "job_3")
    assert why == "" and page == tmp_path / "views" / "job_3.html" and page.stat().st_size > 0.5e6


def test_bad_input_is_a_clear_error(solved, tmp_path, capsys):
    out = tmp_path / "x.html"
    assert cli.main(["view", str(tmp_path / "missing.json"), "--out", str(out)]) == 2
    assert f"path_file: {tmp_path / 'missing.json'} not found" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert cli.main(["view", str(bad), "--out", str(out)]) == 2
    assert "not a JSON path file" in capsys.readouterr().err
    data = json.loads(solved.read_text())
    data["waypoints"][3]["q"] = data["waypoints"][3]["q"][:4]
    short = tmp_path / "short_q.json"
    short.write_text(json.dumps(data))
    assert cli.main(["view", str(short), "--out", str(out)]) == 2
    assert "joint values" in capsys.readouterr().err
    assert cli.main(["view", str(solved), "--out", str(out), "--demonstration", str(tmp_path / "none.mcap")]) == 2
    capsys.readouterr()
    assert not out.exists()   # nothing half-written


def test_report_html_links_a_page_per_solved_cell(tmp_path, capsys):
    record = run_spec(RunSpec("shelf_1", "panda", 0, 1, "keypoint", 30.0))
    assert record["success"], record
    failed = dict(record, planner="demo_guided", success=False, message="time limit")
    (tmp_path / "results.jsonl").write_text(json.dumps(record) + "\n" + json.dumps(failed) + "\n")
    assert cli.main(["report", str(tmp_path)]) == 0
    report = (tmp_path / "report" / "report.html").read_text()
    links = re.findall(r'href="(views/[^"]+)"', report)
    assert links == ["views/shelf_1_panda_keypoint.html"]   # the cell with no solved run has none
    page = tmp_path / "report" / links[0]
    assert "MeshCat" in page.read_text()[:2_000_000]
    assert '<img src="planning_time.png"' in report or "<img" in report
    # Planning the pages again is the slow part: a line per page off a terminal.
    assert "[1/1 runs (100%), 1 solved, 0 failed" in capsys.readouterr().err
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "r2"), "--no-views"]) == 0
    assert "href=\"views/" not in (tmp_path / "r2" / "report.html").read_text()
