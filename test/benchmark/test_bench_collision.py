"""`demo-planner bench-collision`: every check it times gives the same answers as the narrow phase
over every pair, on random configurations and on search-like segments up to their first collision.
(The speeds are measurements, not asserted.)"""

from __future__ import annotations

import json

from demo_planner_ros.cli import main as cli_main


def test_every_check_agrees_with_the_narrow_phase_on_each_robot(capsys) -> None:
    assert cli_main(["bench-collision", "--robots", "panda,iiwa", "--configurations", "400",
                     "--ik-targets", "4", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert [r["robot"] for r in rows] == ["panda", "iiwa"]
    for r in rows:
        assert r["answers_agree"], r["robot"]
        assert 0.0 < r["colliding_share"] < 1.0 and r["segments_planner_over_tree"] > 0.0
