"""The synthesizer's settings and its error."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


class SynthesisError(ValueError):
    """A task the synthesizer cannot demonstrate (unsupported placement, no collision-free carry)."""


@dataclass(frozen=True)
class SynthParams:
    """Timing, path and noise settings (SI units, radians)."""

    rate: float = 30.0                        # frames per second
    rest_time: tuple[float, float] = (0.5, 1.0)   # s still before each grasp (reach) and after each release
    hold_frames: tuple[int, int] = (3, 6)     # grasped but still: hand closing / opening
    # Path.
    slide_lift: float = 0.02                  # m above the support while sliding in/out of a covering piece
    slide_headroom_fraction: float = 0.4      # ... at most this fraction of the free height above the object
    approach_height: tuple[float, float] = (0.05, 0.08)  # m lift / set-down height on open supports
    support_margin: float = 0.01              # m over obstacles at the level of the supports (table top)
    transit_clearance: tuple[float, float] = (0.03, 0.06)  # m over higher obstacles (shelf, objects)
    entry_margin: float = 0.025               # m between the object and a covering piece before sliding in
    overlap: tuple[float, float] = (0.25, 0.4)  # sub-movement overlap (fraction of the shorter one)
    duration_base: float = 0.35               # s; sub-movement duration = base + per_metre * length
    duration_per_metre: float = 1.4
    duration_jitter: tuple[float, float] = (0.9, 1.15)
    careful_factor: float = 1.3               # slower when sliding into / out of a piece and setting down
    check_oversample: int = 8                 # collision samples per frame interval
    max_attempts: int = 12
    raise_step: float = 0.03                  # m the transit rises at least after a blocked route
    # Robot platform (tray).
    platform_clearance: float = 0.08          # m, plan view, between a resting tray and any furniture
    platform_yaw_jitter: float = 0.2          # rad; each rest pose turns the start yaw by up to this
    tray_thickness: float = 0.02              # m; the tray's collision box under the surface polygon
    drive_time_base: float = 1.0              # s; drive duration = base + length / speed + turn / rate
    drive_speed: float = 0.5                  # m/s, mean
    drive_turn_rate: float = 0.5              # rad/s, mean
    # Noise: a raw per-frame estimator, harsher than the GuidedTAMPBenchmark's recordings. Their resting
    # objects jitter by a robust sigma of 0.1-4.4 mm per axis and 0.07-1.5 deg per axis between frames
    # (frame differences / sqrt 2, shelf_0/1/2 and tunnel_0, 10 frames or more from any contact), with
    # no NaN pose and no jump over 4 cm but one: those are curated files, and segmentation must also
    # take what an estimator gives before curation. The bundled bags are made with these values.
    noise: bool = True
    translation_sigma: float = 0.005          # m per axis per frame: the recordings' worst axis (4.4 mm), rounded up
    rotation_sigma: float = float(np.radians(2.0))  # rad per axis per frame: above the recordings' 1.5 deg
    outlier_rate: float = 0.02                # fraction of (object, frame) poses replaced by outliers
    # An outlier lies 5-15 cm off, at or beyond segmentation's in-hand Hampel bound (0.05 m), which
    # catches it by its position; its turn (at most 15 deg) stays under the 0.35 rad rotation bound.
    outlier_distance: tuple[float, float] = (0.05, 0.15)
    outlier_rotation: tuple[float, float] = (0.0, float(np.radians(15.0)))
    dropout_probability: float = 0.6          # chance of a NaN run at each grasp / release of the object
    dropout_frames: tuple[int, int] = (1, 4)  # NaN run length: shorter than the 5-frame debounce
    dropout_window: int = 4                   # frames around the event where the NaN run starts
    missing_frames: int = 3                   # whole frames lost near grasp events (uneven time stamps)
    false_releases: int = 1                   # 1-3 frame release blips during carries
    false_grasps: int = 1                     # 1-3 frame grasp blips of resting objects
    # Blip length: shorter than segmentation's debounce (min_contact_frames = min_release_frames = 5),
    # which must remove every one of them.
    flicker_frames: tuple[int, int] = (1, 3)
    confidence: bool = True                   # estimator confidence: ~0.9, low on outliers, 0 on NaN

    def without_noise(self) -> SynthParams:
        return replace(self, noise=False)
