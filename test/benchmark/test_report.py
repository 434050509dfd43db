"""`demo-planner report`: figures and report.md from a hand-written results.jsonl (numbers known), the
noise-sweep heat map, and the bench-planner table."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from demo_planner_ros import cli
from demo_planner_ros.benchmark.records import read_results
from demo_planner_ros.benchmark.report import cell_stats, planner_table

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _record(task, robot, pose, seed, planner, success, time, iterations, length, **extra):
    return {"task": task, "robot": robot, "robot_pose_id": pose, "seed": seed, "planner": planner,
            "success": success, "planning_time": time, "iterations": iterations,
            "path_length": length if success else 0.0, "num_grasps": 1 if success else 0,
            "message": "solved" if success else "time limit", "status": "ok", **extra}


def _sweep_records() -> list[dict]:
    """shelf_1 and tunnel x panda and ur5 x poses 0-1 x seeds 1-4 x three planners.

    demo_guided always solves in 1 + seed/10 s with 10*seed iterations; keypoint solves seeds 1-3
    (2 s each); hpp solves seeds 1-2 in 4 s and times out (10 s) otherwise."""
    out = []
    for task in ("shelf_1", "tunnel"):
        for robot in ("panda", "ur5"):
            for pose in (0, 1):
                for seed in (1, 2, 3, 4):
                    profile = {"collision_s": 0.5, "ik_s": 0.25, "other_s": 0.25}
                    out.append(_record(task, robot, pose, seed, "demo_guided", True, 1 + seed / 10, 10 * seed,
                                       5.0 + seed, profile=profile))
                    out.append(_record(task, robot, pose, seed, "keypoint", seed <= 3, 2.0, 40, 8.0,
                                       profile=profile))
                    out.append(_record(task, robot, pose, seed, "hpp", seed <= 2, 4.0 if seed <= 2 else 10.0,
                                       100, 12.0))
    return out


def _write(path, records):
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def test_cell_stats_numbers():
    recs = [r for r in _sweep_records() if r["task"] == "shelf_1" and r["robot"] == "panda"]
    hpp = cell_stats([r for r in recs if r["planner"] == "hpp"])
    assert hpp.runs == 8 and hpp.success_rate == 0.5
    assert hpp.median_time == 7.0 and math.isclose(hpp.p90_time, 10.0)
    assert hpp.median_path_length == 12.0              # solved runs only
    ours = cell_stats([r for r in recs if r["planner"] == "demo_guided"])
    assert math.isclose(ours.median_time, 1.25) and ours.median_iterations == 25
    assert math.isclose(ours.profile_share["collision"], 0.5)
    assert hpp.mean_time_solved == 4.0 and hpp.failure_classes == {"time limit": 4}


def test_failure_classes_drop_numbers_and_notes():
    from demo_planner_ros.benchmark.report import failure_class

    a = _record("t", "panda", 0, 1, "hpp", False, 59.2, 0, 0, message="HPP: time out (59.2178s) reached [hpp; x]")
    b = _record("t", "panda", 0, 2, "hpp", False, 58.9, 0, 0, message="HPP: time out (58.9579s) reached [hpp; y]")
    assert failure_class(a) == failure_class(b) == "HPP: time out (Ns) reached"
    assert failure_class({**a, "status": "timeout"}) == "run timeout"


def test_report_renders_figures_and_markdown(tmp_path):
    _write(tmp_path / "results.jsonl", _sweep_records())
    out = tmp_path / "figs"
    assert cli.main(["report", str(tmp_path), "--out", str(out)]) == 0
    for name in ("paper", "success_rate", "planning_time", "iterations", "path_length", "grasps",
                 "poses_shelf_1_panda", "poses_tunnel_ur5"):
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 5000, name
    md = (out / "report.md").read_text()
    # Cell rows: runs, success, median and p90 time, mean time over solved runs, median iterations,
    # median and mean path length, median and mean grasps.
    assert "| shelf_1 | panda | demo_guided | 8 | 100 % | 1.25 | 1.40 | 1.25 | 25 | 7.50 | 7.50 | 1 | 1.00 |" in md
    assert "| tunnel | ur5 | hpp | 8 | 50 % | 7.00 | 10.00 | 4.00 | 100 | 12.00 | 12.00 | 1 | 1.00 |" in md
    # Unsolved runs by class: hpp fails seeds 3 and 4 on both poses.
    assert "| tunnel | ur5 | hpp | 4 | time limit |" in md
    # Ratios vs HPP: keypoint success 0.75 / 0.5, median time 7.0 / 2.0.
    assert "| shelf_1 | panda | keypoint | 1.50 | 3.50 |" in md
    assert "| shelf_1 | panda | demo_guided | 2.00 | 5.60 |" in md
    assert "![poses_tunnel_panda](poses_tunnel_panda.png)" in md
    cells = json.loads((out / "cells.json").read_text())
    assert len(cells) == 2 * 2 * 3


def test_report_of_empty_folder_is_a_clear_error(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path)]) == 2
    assert "no benchmark records" in capsys.readouterr().err


def test_noise_sweep_heat_map(tmp_path):
    records = []
    for t in (0.0, 0.1, 0.4):
        for r_deg in (0.0, 5.0):
            for seed in (1, 2):
                ok = not (t == 0.4 and seed == 2)
                records.append(_record("shelf_1", "panda", 0, seed, "demo_guided", ok, 1.0, int(100 * t) + seed, 6.0,
                                       params={"translation_noise": t, "rotation_noise": math.radians(r_deg)}))
    _write(tmp_path / "results.jsonl", records)
    assert cli.main(["report", str(tmp_path)]) == 0
    assert (tmp_path / "report" / "noise_heatmap.png").read_bytes()[:8] == PNG_MAGIC
    md = (tmp_path / "report" / "report.md").read_text()
    assert "| 0.4 | 5 | 2 | 50 % | 42 |" in md             # median of 41 and 42 iterations -> "42" at 0 digits
    assert "| 0 | 0 | 2 | 100 % | 2 |" in md


def test_planner_table_ratios():
    table, ratios = planner_table(_sweep_records())
    row = next(line for line in table.splitlines() if line.startswith("tunnel") and "demo_guided" in line)
    assert "100%" in row and "1.25" in row and "50%" in row    # success, median time, collision share
    # demo_guided / keypoint: median iterations 25/40, median time 1.25/2.0, success 1/0.75.
    line = next(line for line in ratios.splitlines() if line.startswith("shelf_1") and "ur5" in line)
    assert line.split()[-3:] == ["0.62", "0.62", "1.33"]




@pytest.mark.skipif(not (Path(__file__).resolve().parents[2] / "bags" / "shelf_1.mcap").exists(),
                    reason="bags/shelf_1.mcap not generated")
def test_real_noise_sweep_runs_through_the_runner(tmp_path):
    args = ["report", str(tmp_path), "--noise-sweep", "--translations", "0,0.4", "--rotations-deg", "0",
            "--tasks", "shelf_1", "--robots", "panda", "--poses", "0", "--seeds", "1", "--max-time", "20"]
    assert cli.main(args) == 0
    records = read_results(tmp_path)
    assert sorted(r["params"]["translation_noise"] for r in records) == [0.0, 0.4]
    assert {r["planner"] for r in records} == {"demo_guided"}
    assert (tmp_path / "report" / "noise_heatmap.png").read_bytes()[:8] == PNG_MAGIC
    # Rerun with --resume: nothing left to run, the report is redrawn from the same 2 records.
    assert cli.main(args + ["--resume"]) == 0
    assert len(read_results(tmp_path)) == 2


def test_the_report_lists_each_placement_of_the_planner_own():
    from demo_planner_ros.benchmark.report import markdown_report

    record = {"task": "gtamp_shelf_2", "robot": "ur5", "robot_pose_id": 2, "seed": 3, "planner": "demo_guided",
              "success": True, "planning_time": 4.5, "iterations": 226, "path_length": 20.0, "num_grasps": 4,
              "message": "solved", "status": "ok",
              "departures": [{"object": "mustard_bottle", "stage": 2, "support": "table", "xyz": [0.4, 0.2, 0.85],
                              "quat_xyzw": [0, 0, 0, 1], "distance_m": 0.147, "angle_deg": 18.6,
                              "why": "no handle both grasps it at its start placement (stage 1) and releases it"}]}
    md = markdown_report([record], [])
    assert "## Placements of the planner's own" in md
    assert "| gtamp_shelf_2 | ur5 | 2 | 3 | demo_guided | solved | mustard_bottle | 2 | table | 14.7 cm, 19 deg |" in md
