"""The plan page in a real headless browser (Debian's chromium driven by Playwright), network blocked.

One shelf_1 plan, one browser, one page load: the page opens at #t=0, draws with no request leaving
the file, differs at #t=end where the robot is, and its play/pause and slider move the clock.
Skips, saying why, when chromium or Playwright is missing (tools/ensure_system_deps.sh installs
chromium).
"""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np
import pytest

from demo_planner_ros.planning.api import PlanRequest, plan
from demo_planner_ros.visualization.browser import BrowserUnavailable, find_chromium, offline_browser
from demo_planner_ros.visualization.plan_page import write_plan_page

try:
    find_chromium()
    import playwright.sync_api  # noqa: F401
except (BrowserUnavailable, ImportError) as exc:
    pytest.skip(f"no headless browser for the viewer test: {exc}", allow_module_level=True)

from PIL import Image  # only once the browser is known to exist

CHANGED_LEVEL = 40        # levels (0-255) in some colour channel for a pixel to count as changed


@pytest.fixture(scope="module")
def page_file(tmp_path_factory) -> Path:
    outcome = plan(PlanRequest("shelf_1", planner="keypoint", seed=1, max_planning_time=30))
    assert outcome.success, outcome.message
    return write_plan_page(outcome.path, tmp_path_factory.mktemp("page") / "plan.html").out


def _rgb(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def _changed_share(a: np.ndarray, b: np.ndarray, box) -> float:
    x0, y0, x1, y1 = box
    region = np.abs(a[y0:y1, x0:x1] - b[y0:y1, x0:x1]).max(axis=-1)
    return float(np.mean(region > CHANGED_LEVEL)) if region.size else 0.0


def _box(page, node: str) -> list[int]:
    return page.evaluate(f"window.planView.screenBox({node!r})")


def _union(a, b) -> list[int]:
    return [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]


def test_page_plays_offline_and_shows_the_motion(page_file):
    with offline_browser() as view:
        seconds = view.open(page_file, "t=0")
        page = view.page
        duration = page.evaluate("window.planView.duration")
        transfer = next(s for s in page.evaluate("window.planView.steps") if s["action"] == "transfer")
        mid_transfer = round((transfer["start"] + transfer["end"]) / 2, 2)
        assert page.evaluate("window.planView.time()") == 0 and duration > 1.0
        start = _rgb(view.screenshot())
        box_at_start = _box(page, "plan/objects/cracker_box")

        # The plan ends where it started (the robot returns to its start configuration), so t = end
        # differs from t = 0 where the box was and where it now is.
        view.show("t=end")
        assert page.evaluate("window.planView.time()") == pytest.approx(duration)
        end = _rgb(view.screenshot())
        box_at_end = _box(page, "plan/objects/cracker_box")
        assert np.hypot(box_at_end[0] - box_at_start[0], box_at_end[1] - box_at_start[1]) > 20
        assert _changed_share(start, end, box_at_start) > 0.05
        assert _changed_share(start, end, box_at_end) > 0.05
        height, width = start.shape[:2]
        assert _changed_share(start, end, (0, height - 150, 150, height - 60)) == 0.0   # empty corner

        # The robot itself, alone on the page (objects and gripper path hidden): it has moved
        # mid-transfer, where its pixels differ from t = 0, and it is back at t = end.
        page.evaluate("window.planView.setVisible('plan/objects', false); "
                      "window.planView.setVisible('plan/gripper_path', false)")
        view.show("t=0")
        robot_start = _rgb(view.screenshot())
        robot_box_start = _box(page, "plan/robot")
        view.show(f"t={mid_transfer}")
        assert page.evaluate("window.planView.time()") == pytest.approx(mid_transfer)
        robot_mid = _rgb(view.screenshot())
        robot_box = _union(robot_box_start, _box(page, "plan/robot"))
        assert robot_box[2] - robot_box[0] > 50 and robot_box[3] - robot_box[1] > 50, robot_box
        assert _changed_share(robot_start, robot_mid, robot_box) > 0.05
        view.show("t=end")
        assert _changed_share(robot_start, _rgb(view.screenshot()), robot_box) < 0.001
        # The camera frames the whole plan: the robot and the held box stay clear of the canvas's
        # edges (a box is clipped to the canvas), from start to end.
        canvas = page.evaluate("[document.querySelector('#meshcat-pane canvas').clientWidth, "
                               "document.querySelector('#meshcat-pane canvas').clientHeight]")
        page.evaluate("window.planView.setVisible('plan/objects', true)")
        for t in ("0", str(mid_transfer), "end"):
            view.show(f"t={t}")
            for node in ("plan/robot", "plan/objects/cracker_box"):
                x0, y0, x1, y1 = _box(page, node)
                assert 0 < x0 and 0 < y0 and x1 < canvas[0] and y1 < canvas[1], (t, node, (x0, y0, x1, y1))

        # Play from 0 moves the clock and the slider; pause stops both.
        page.fill("#time", "0")
        page.dispatch_event("#time", "input")
        page.click("#play")
        page.wait_for_function("window.planView.time() > 0.3", timeout=10_000)
        page.click("#play")
        paused_at = page.evaluate("window.planView.time()")
        time.sleep(0.3)
        assert page.evaluate("window.planView.time()") == paused_at
        assert float(page.input_value("#time")) == pytest.approx(paused_at, abs=0.01)
        assert page.text_content("#play") == "Play"

        assert view.blocked == [] and view.failed == [] and view.errors == []
    print(f"\nshelf_1 page ({page_file.stat().st_size / 1e6:.2f} MB) loaded and drawn in {seconds:.2f} s")


def test_a_request_leaving_the_file_is_counted(tmp_path):
    """The offline check can fail: a page that fetches something is caught, not silently served."""
    leaky = tmp_path / "leaky.html"
    leaky.write_text('<!DOCTYPE html><html><body><img src="http://example.invalid/x.png">'
                     '<script>document.body.dataset.ready = "true"; window.planView = '
                     '{rendered: function () { return Promise.resolve(); }};</script></body></html>')
    with offline_browser() as view:
        view.open(leaky)
        view.page.wait_for_timeout(200)
        assert view.blocked == ["http://example.invalid/x.png"]
        assert view.failed == ["http://example.invalid/x.png"]
