"""`demo-planner plan`'s progress line: the phase and the search's counts on a terminal, nothing in logs."""

from __future__ import annotations

import io

from demo_planner_ros.cancellation import CancelToken, cancel_scope, phase
from demo_planner_ros.commands.plan_progress import PlanProgressLine
from demo_planner_ros.planning.api import PlanRequest, plan
from demo_planner_ros.planning.rrt import SearchProgress


def test_the_line_names_the_phase_and_the_search_counts() -> None:
    token = CancelToken()
    shown = PlanProgressLine(token, io.StringIO(), tty=True)
    assert shown.line().startswith("plan: starting")
    with cancel_scope(token):
        phase("search")
    shown.on_search(SearchProgress(iterations=120, trees=7, nodes=430, elapsed=1.0))
    assert shown.line().startswith("plan: search, 120 iterations, 7 trees, 430 nodes, ")
    with cancel_scope(token):
        phase("validation")
    assert shown.line().startswith("plan: validation, ")


def test_a_real_plan_draws_on_a_terminal_and_writes_nothing_to_a_log() -> None:
    for tty in (True, False):
        token, stream = CancelToken(), io.StringIO()
        with PlanProgressLine(token, stream, tty=tty) as shown:
            outcome = plan(PlanRequest("shelf_3", robot="panda", planner="demo_guided", seed=1, cancel=token,
                                       progress=shown.on_search))
        assert outcome.success, outcome.message
        text = stream.getvalue()
        if tty:
            assert "\rplan: " in text and text.endswith("\r")
            assert shown.search is not None and shown.search.iterations == outcome.iterations
        else:
            assert text == ""
