"""planning.api: the configuration's overrides (dotted and flat names, types, ranges), the planner
registry, and that a plan is checked with the configuration's validation section."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.demonstration.segmentation import DemonstrationError, SegmentationParams
from demo_planner_ros.planning.api import (
    FLAT_NAMES,
    PLANNERS,
    PlannerConfig,
    PlanRequest,
    canonical_name,
    parse_overrides,
    plan,
    planner_entry,
)
from demo_planner_ros.planning.validation import validate_path
from demo_planner_ros.scene.task import load_task

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"


def test_dotted_and_flat_names_set_the_same_setting_and_leave_the_rest():
    base = PlannerConfig()
    dotted = base.with_overrides({"sampling.translation_sigma": 0.1, "search.tracking.max_steps": "4"})
    flat = base.with_overrides({"translation_noise": "0.1", "search.tracking.max_steps": 4})
    assert dotted == flat
    assert dotted.sampling.translation_sigma == 0.1 and dotted.search.tracking.max_steps == 4
    assert base.sampling.translation_sigma == 0.2     # the original is untouched (frozen)
    changed = {k for k, v in dotted.values().items() if base.values()[k] != v}
    assert changed == {"sampling.translation_sigma", "search.tracking.max_steps"}
    with pytest.raises(dataclasses.FrozenInstanceError):
        base.search.extend_step = 1.0


def test_every_flat_name_maps_onto_a_setting_of_its_type():
    defaults = PlannerConfig().values()
    for flat, dotted in FLAT_NAMES.items():
        assert dotted in defaults, flat
        assert PlannerConfig().get(flat) == defaults[dotted]
    assert canonical_name("resolution") == "search.resolution"


def test_unknown_names_wrong_types_and_out_of_range_values_are_refused_clearly():
    config = PlannerConfig()
    with pytest.raises(ValueError, match=r"'sampling.noise' is not a planner parameter \(known: .*"
                                         r"sampling.translation_sigma.*flat names: .*translation_noise"):
        config.with_overrides({"sampling.noise": 0.1})
    with pytest.raises(ValueError, match="search.extend_step expects a number, got 'far'"):
        config.with_overrides({"search.extend_step": "far"})
    with pytest.raises(ValueError, match="shortcut_attempts expects an integer, got '1.5'"):
        config.with_overrides({"shortcut_attempts": "1.5"})
    with pytest.raises(ValueError, match="hpp.straight_lift expects true or false"):
        config.with_overrides({"hpp.straight_lift": 1})
    with pytest.raises(ValueError, match="translation_noise must be a finite number >= 0, got -1"):
        config.with_overrides({"translation_noise": "-1"})
    with pytest.raises(ValueError, match="must be a finite number, got nan"):
        config.with_overrides({"search.resolution": float("nan")})
    with pytest.raises(ValueError, match="reachability_order must be one of handle_by_handle, handles_in_turn"):
        config.with_overrides({"reachability_order": "random"})
    with pytest.raises(ValueError, match="validation parameter resolution must be a positive finite number"):
        config.with_overrides({"validation.resolution": 0.0})
    assert config.with_overrides({"transitions.lift_heights": "0.02,0.01"}).transitions.lift_heights == (0.02, 0.01)
    assert config.with_overrides({"rotation_noise": math.radians(2)}).sampling.rotation_sigma == math.radians(2)


def test_segmentation_settings_beat_the_task_files_which_beat_the_defaults():
    task = load_task("gtamp_shelf_1")   # its file: min_contact_frames 1, min_release_frames 1, refuse off
    curated = {"min_contact_frames": 1, "min_release_frames": 1, "refuse_resting_motion": False}
    assert task.segmentation == curated
    assert PlannerConfig().segmentation_for(task) == SegmentationParams(**curated)
    assert PlannerConfig().segmentation_for(load_task("shelf_1")) == SegmentationParams()
    # A setting the user names wins, even at its default value; the task file keeps the rest.
    config = PlannerConfig().with_overrides({"segmentation.refuse_resting_motion": "true",
                                             "segmentation.in_hand_window": 5})
    assert config.segmentation_for(task) == SegmentationParams(**{**curated, "refuse_resting_motion": True},
                                                               in_hand_window=5)
    # So does a configuration built with a section of its own.
    direct = PlannerConfig(segmentation=SegmentationParams(min_contact_frames=4))
    assert direct.segmentation_for(task).min_contact_frames == 4
    assert "overridden" not in config.values() and config.get("segmentation.in_hand_window") == 5
    with pytest.raises(ValueError, match=r"segmentation.min_contact_frames must be a finite number >= 1, got 0"):
        config.with_overrides({"segmentation.min_contact_frames": "0"})
    with pytest.raises(ValueError, match=r"segmentation.min_confidence must be a finite number >= 0 and <= 1"):
        config.with_overrides({"segmentation.min_confidence": 2})
    with pytest.raises(ValueError, match=r"'segmentation.window' is not a planner parameter \(known: .*"
                                         r"segmentation.motion_window"):
        config.with_overrides({"segmentation.window": 5})


def test_a_segmentation_override_reaches_the_segmentation(capsys):
    """gtamp_shelf_1's mustard bottle drifts 6 cm while resting: its task file lets that pass, the
    default refuses it. The user's default-valued override must win over the task file."""
    config = PlannerConfig().with_overrides({"segmentation.refuse_resting_motion": "true"})
    with pytest.raises(DemonstrationError, match=r"object 'mustard_bottle' moves 6\.0 cm"):
        plan(PlanRequest("gtamp_shelf_1", "panda", 0, planner="keypoint", max_iterations=1, config=config))
    assert cli_main(["plan", "--task", "gtamp_shelf_1", "--planner", "keypoint", "--max-iterations", "1",
                     "--param", "segmentation.refuse_resting_motion=true"]) == 2
    assert "object 'mustard_bottle' moves 6.0 cm" in capsys.readouterr().err
    assert cli_main(["plan", "--task", "shelf_1", "--param", "segmentation.gap=-1"]) == 2
    assert "segmentation.gap must be a finite number >= 0, got -1" in capsys.readouterr().err


def test_parse_overrides_names_the_flag():
    assert parse_overrides(["translation_noise=0.1", " search.seed_noise = 0.05 "]) == {
        "translation_noise": "0.1", "search.seed_noise": "0.05"}
    assert parse_overrides(["segmentation.gap=0.002"], "--variant") == {"segmentation.gap": "0.002"}
    with pytest.raises(ValueError, match="--variant 'x': expected NAME=VALUE"):
        parse_overrides(["x"], "--variant")
    with pytest.raises(ValueError, match="--param 'x' is not a planner parameter"):
        parse_overrides(["x=1"])


def test_the_recorded_sweeps_parameters_still_read():
    """docs/results/*/sweep.json record the flat names of the sweeps that made them."""
    recorded = []
    for sweep in sorted(RESULTS.glob("*/sweep.json")):
        config = json.loads(sweep.read_text())["config"]
        recorded.append(config.get("params") or {})
        recorded += list((config.get("variants") or {}).values())
    assert any(recorded), "no recorded parameters found"
    for params in recorded:
        PlannerConfig().with_overrides(params)


def test_the_registry_holds_each_planners_traits():
    assert PLANNERS == ("demo_guided", "keypoint", "hpp")
    guided, keypoint, hpp = (planner_entry(name) for name in PLANNERS)
    assert guided.needs_demonstration and guided.guided_sampling and not guided.baseline
    assert not keypoint.needs_demonstration and not keypoint.guided_sampling
    assert hpp.baseline and hpp.available()
    with pytest.raises(ValueError, match=r"unknown planner 'rrt' \(planners: demo_guided, keypoint, hpp\)"):
        planner_entry("rrt")
    with pytest.raises(ValueError, match="unknown planner 'rrt'"):
        plan(PlanRequest("shelf_1", planner="rrt"))


def test_the_plan_is_densified_and_checked_with_the_configurations_validation_section():
    config = PlannerConfig().with_overrides({"validation.max_waypoint_step": 0.02})
    outcome = plan(PlanRequest("shelf_1", "panda", 0, planner="keypoint", seed=1, max_planning_time=30,
                               config=config))
    assert outcome.success, outcome.message
    q = outcome.path.configurations()
    same_state = [k for k in range(len(q) - 1)
                  if outcome.path.waypoints[k].state == outcome.path.waypoints[k + 1].state]
    assert max(np.max(np.abs(q[k + 1] - q[k])) for k in same_state) <= 0.02 + 1e-9
    assert validate_path(outcome.path, config.validation).valid
