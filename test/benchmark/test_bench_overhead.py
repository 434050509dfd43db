"""`demo-planner bench-overhead`: its tables come out, one row per robot, bag and service figure.
(The figures are measurements, not asserted; a test asserts what the measured parts do.)"""

from __future__ import annotations

import json

import pytest
import yaml

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.scene.task import TASKS_DIR


def test_json_has_a_row_per_robot_and_bag(capsys) -> None:
    assert cli_main(["bench-overhead", "--robots", "panda,ur5", "--poses", "3", "--tasks", "shelf_1",
                     "--repeats", "1", "--no-service", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["robot"] for r in out["robot_loads"]] == ["panda", "ur5"]
    assert all(r["poses"] == 3 and 0 < r["median_ms"] <= r["max_ms"] for r in out["robot_loads"])
    [bag] = out["segmentations"]
    assert bag["task"] == "shelf_1" and bag["frames"] > 0 and bag["objects"] == 1 and bag["segment_ms"] > 0
    assert out["service"] is None


def test_table_with_the_planner_service(ros_domain, capsys) -> None:
    # The service part starts its own node and client on this test's DDS domain (ROS_DOMAIN_ID is set).
    assert cli_main(["bench-overhead", "--robots", "panda", "--poses", "2", "--tasks", "shelf_1",
                     "--repeats", "1", "--requests", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for label in ("panda", "shelf_1", "request -> job start", "plan returned -> response",
                  "round trip - planning time", "cancel -> result"):
        assert any(line.startswith(label) for line in lines), (label, lines)


def test_bad_counts_and_a_task_without_a_bag_are_refused(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        cli_main(["bench-overhead", "--poses", "0"])
    assert exit_.value.code == 2 and "must be a finite number >= 1, got 0" in capsys.readouterr().err
    shelf = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    shelf.pop("demonstration")
    (tmp_path / "no_bag.yaml").write_text(yaml.safe_dump(shelf))
    assert cli_main(["bench-overhead", "--robots", "panda", "--poses", "1", "--tasks", str(tmp_path / "no_bag.yaml"),
                     "--no-service"]) == 2
    assert "task shelf_1 has no demonstration bag to segment" in capsys.readouterr().err
