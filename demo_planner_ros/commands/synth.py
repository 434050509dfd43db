"""`demo-planner synth`: synthesize a demonstration bag (noisy frames + ground truth) for a task."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

from demo_planner_ros.demonstration.mcap_io import write_demonstration_bag
from demo_planner_ros.demonstration.synthesis import SynthParams, synthesize_with_report
from demo_planner_ros.scene.task import load_task


def run(args: argparse.Namespace) -> int:
    params = SynthParams()
    if args.translation_noise_mm is not None:
        params = replace(params, translation_sigma=args.translation_noise_mm / 1000.0)
    if args.rotation_noise_deg is not None:
        params = replace(params, rotation_sigma=math.radians(args.rotation_noise_deg))
    if args.outlier_rate is not None:
        params = replace(params, outlier_rate=args.outlier_rate)
    if args.no_noise:
        params = params.without_noise()
    task = load_task(args.task)
    result = synthesize_with_report(task, args.seed, params)
    path = write_demonstration_bag(Path(args.out), result.noisy, ground_truth=result.truth, task=task.name)
    truth, noisy = result.truth, result.noisy
    print(f"{path}: task {task.name}, seed {args.seed}, {noisy.num_frames} frames "
          f"({truth.num_frames} true, {truth.times[-1]:.1f} s at {params.rate:g} fps), "
          f"{path.stat().st_size / 1024:.0f} KiB")
    for c in result.carries:
        print(f"  carry {c.object_id:<16} frames {c.first_frame}-{c.last_frame}, "
              f"transit at z={c.transit_height:.3f} m, "
              f"{len(c.via_points)} via points, {c.check.samples} poses checked ({c.check.pairs} pairs, "
              f"attempt {c.attempts}), min clearance {1000 * c.check.min_clearance:.1f} mm ({c.check.closest})")
    return 0
