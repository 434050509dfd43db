"""The fault suite of issue 32 in its short form: `tools/hostile_node.py --short` against a real
planner_node process (bad inputs, decompression bombs, the clear race, an orphaned goal with a second
client alive, a 300-request burst, cancel in two phases, SIGTERM with a bomb bag in flight). It
exits 0 only when every floor it measures holds; the full form's tables are in
docs/results/hostile_2026_12_24/."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[2] / "tools" / "hostile_node.py"


@pytest.mark.timeout(240)
def test_the_short_fault_suite_holds_every_floor(ros_domain) -> None:   # ros_domain: a domain of its own
    done = subprocess.run([sys.executable, str(TOOL), "--short", "--domain", os.environ["ROS_DOMAIN_ID"]],
                          capture_output=True, text=True, timeout=230, env=dict(os.environ))
    floors = done.stdout[done.stdout.find("## Floors"):]
    assert done.returncode == 0, floors or (done.stdout[-3000:] + done.stderr[-3000:])
    assert "| NO |" not in floors and floors.count("| yes |") >= 6, floors
