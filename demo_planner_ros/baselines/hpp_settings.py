"""The HPP baseline's settings: a light module of its own, so that the planner configuration
(`planning.api.PlannerConfig.hpp`) holds them without importing the adapter."""

from __future__ import annotations

from dataclasses import dataclass

VARIANTS = ("hpp", "hpp_shortcut")


@dataclass(frozen=True)
class HppSettings:
    """Set-up of the HPP run (see hpp_worker's docstring for why each choice)."""

    variant: str = "hpp"                # or "hpp_shortcut" (HPP's RandomShortcut after solving)
    # HPP Discretized path validation step (path parameter). On shelf_1 poses 0-4 x 6 seeds, 0.01 /
    # 0.005 / 0.002 had 2 / 1 / 0 of 30 paths refused by our validation (a collision HPP stepped
    # over) at median solve+set-up times of 0.6 / 0.9 / 2.1 s.
    validation_step: float = 0.005
    sample_step: float = 0.04           # rad per joint between returned samples (our limit: 0.05)
    placement_margin: float = 1e-3      # m
    preplace_distance: float = 0.03     # m, as our planner's lift height
    # HPP progressive path projector step (0 = none). Without it HPP accepted a lay-down path whose
    # projection jumps between IK branches (0.14 rad between samples 1/4096 apart); no time cost.
    projector_step: float = 0.1
    straight_approach: bool = True
    straight_lift: bool = True
    # SRDF gripper clearance. HPP's pre-grasp distance is gripper + handle clearance; 0 makes it the
    # handle clearance alone, the approach distance of our own planner. None = the robot's 0.08 m
    # (the benchmark SRDF): 0.155 m for the cracker box, which puts the shelf_1 goal out of reach
    # of the Panda at pose 1 (no pre-grasp IK for any handle; with 0 it solves in about 1 s).
    gripper_clearance: float | None = 0.0
