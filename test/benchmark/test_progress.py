"""The sweep's progress: tqdm's bar on a terminal, one line per run in logs."""

from __future__ import annotations

import io
import re

from demo_planner_ros.benchmark.progress import ProgressBar, format_duration


def _record(success: bool, seed: int) -> dict:
    return {"task": "shelf_1", "robot": "panda", "robot_pose_id": 2, "seed": seed, "planner": "keypoint",
            "success": success, "planning_time": 1.25}


def test_log_lines_name_each_run_and_the_counts():
    stream = io.StringIO()
    bar = ProgressBar(3, stream, tty=False)
    bar.total = 2  # a resumed sweep: the runner sets what is left
    for k, ok in enumerate((True, False)):
        bar.update(_record(ok, k + 1))
    bar.finish()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2
    assert re.fullmatch(r"\[1/2 runs \(50%\), 1 solved, 0 failed, elapsed \d+s, ETA \d+s\] "
                        r"shelf_1/panda/pose 2/seed 1/keypoint: solved in 1\.25 s", lines[0]), lines[0]
    assert lines[1].startswith("[2/2 runs (100%), 1 solved, 1 failed, ")
    assert lines[1].endswith("seed 2/keypoint: failed in 1.25 s")


def test_terminal_bar_is_redrawn_in_place_with_the_counts():
    stream = io.StringIO()
    bar = ProgressBar(5, stream, tty=True)
    bar.total = 3
    for k, ok in enumerate((True, False, True)):
        bar.update(_record(ok, k + 1))
    bar.finish()
    text = stream.getvalue()
    assert "\r" in text and text.endswith("\n") and text.count("\n") == 1
    last = text.rstrip("\n").split("\r")[-1]
    assert re.search(r"100%\|#+\| 3/3 runs, 2 solved, 1 failed, elapsed \d\d:\d\d, ETA \d\d:\d\d$", last), last


def test_durations():
    assert [format_duration(s) for s in (0.4, 59, 61, 3600 + 125)] == ["0s", "59s", "1m01s", "1h02m"]
