"""Figures and tables of a sweep's results.jsonl.

Statistics per cell (task, robot, planner):
- success rate over all runs;
- planning time and iterations over all runs (a failed run counts with the time it used, usually the
  limit, so a planner cannot look fast by failing early);
- path length and number of grasps over the solved runs only (a failed run has none);
- means over the solved runs, as the thesis and the ICRA 2023 paper report them, beside the medians;
- the unsolved runs by failure class (the planner's message with its numbers taken out).
Figures (matplotlib, Agg): one PNG per metric with a panel per task, robots on the x axis and planners
side by side (median bars, whiskers 25th-75th percentile); one PNG per task x robot with bars per
robot base pose for each planner (the thesis's figures 5.2-5.7); a heat map for a noise sweep.
"""

from __future__ import annotations

import html
import json
import math
import re
import textwrap
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from demo_planner_ros.benchmark.progress import ProgressBar
from demo_planner_ros.benchmark.records import read_results, split_variant
from demo_planner_ros.planning.api import PLANNERS, PlannerConfig, PlanRequest, canonical_name, plan, planner_entry
from demo_planner_ros.visualization.plan_page import write_plan_page

PLANNER_ORDER = PLANNERS   # the registry's order
PLANNER_COLORS = {"demo_guided": "#1f77b4", "keypoint": "#ff7f0e", "hpp": "#2ca02c"}
OURS = tuple(name for name in PLANNERS if not planner_entry(name).baseline)
NOISE_PARAMS = ("sampling.translation_sigma", "sampling.rotation_sigma")   # dotted names


def _ordered(names: Iterable[str], order: Iterable[str] = ()) -> list[str]:
    order = list(order)
    names = set(names)
    return [n for n in order if n in names] + sorted(n for n in names if n not in order)


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else math.nan


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


@dataclass
class CellStats:
    runs: int
    solved: int
    success_rate: float
    median_time: float
    p90_time: float
    p25_time: float
    p75_time: float
    median_iterations: float
    p25_iterations: float
    p75_iterations: float
    median_path_length: float        # solved runs only
    p25_path_length: float
    p75_path_length: float
    time_per_iteration: float        # total time / total iterations, NaN without iterations
    mean_time_solved: float          # the paper's statistics: means over solved runs
    mean_path_length: float
    median_grasps: float             # solved runs only
    p25_grasps: float
    p75_grasps: float
    mean_grasps: float
    profile_share: dict[str, float] = field(default_factory=dict)   # collision/ik/other share of time
    failures: dict[str, int] = field(default_factory=dict)          # status -> count, non-ok only
    failure_classes: dict[str, int] = field(default_factory=dict)   # failure_class -> count, unsolved runs


def failure_class(record: dict[str, Any]) -> str:
    """What an unsolved run ran into, as a class shared by runs that failed alike: its status when
    the run did not answer (timeout, crashed), else its message with numbers and bracketed notes
    replaced, e.g. "time limit (N s) reached"."""
    if record.get("status", "ok") != "ok":
        return f"run {record['status']}"
    message = re.sub(r"\[[^\]]*\]", "", str(record.get("message", "")))
    message = re.sub(r"\d+(\.\d+)?(e-?\d+)?", "N", message)
    return " ".join(message.split())[:160] or "no message"


def cell_stats(records: list[dict[str, Any]]) -> CellStats:
    times = [float(r["planning_time"]) for r in records]
    iters = [float(r["iterations"]) for r in records]
    lengths = [float(r["path_length"]) for r in records if r["success"]]
    grasps = [float(r.get("num_grasps", 0)) for r in records if r["success"]]
    solved_times = [float(r["planning_time"]) for r in records if r["success"]]
    solved = sum(bool(r["success"]) for r in records)
    classes: dict[str, int] = defaultdict(int)
    for r in records:
        if not r["success"]:
            classes[failure_class(r)] += 1
    total_iters = sum(iters)
    profile_totals: dict[str, float] = defaultdict(float)
    for r in records:
        for k in ("collision_s", "ik_s", "other_s"):
            profile_totals[k] += float((r.get("profile") or {}).get(k, 0.0))
    profiled = sum(profile_totals.values())
    share = {k.removesuffix("_s"): v / profiled for k, v in profile_totals.items()} if profiled > 0 else {}
    failures: dict[str, int] = defaultdict(int)
    for r in records:
        if r.get("status", "ok") != "ok":
            failures[r["status"]] += 1
    return CellStats(
        runs=len(records), solved=solved, success_rate=solved / len(records) if records else math.nan,
        median_time=_median(times), p90_time=_pct(times, 90), p25_time=_pct(times, 25), p75_time=_pct(times, 75),
        median_iterations=_median(iters), p25_iterations=_pct(iters, 25), p75_iterations=_pct(iters, 75),
        median_path_length=_median(lengths), p25_path_length=_pct(lengths, 25), p75_path_length=_pct(lengths, 75),
        time_per_iteration=sum(times) / total_iters if total_iters > 0 else math.nan,
        mean_time_solved=_mean(solved_times), mean_path_length=_mean(lengths),
        median_grasps=_median(grasps), p25_grasps=_pct(grasps, 25), p75_grasps=_pct(grasps, 75),
        mean_grasps=_mean(grasps),
        profile_share=share, failures=dict(failures), failure_classes=dict(classes))


def group(records: list[dict[str, Any]], keys: tuple[str, ...]) -> dict[tuple, list[dict[str, Any]]]:
    out: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        out[tuple(r[k] for k in keys)].append(r)
    return dict(out)


def cells(records: list[dict[str, Any]]) -> dict[tuple[str, str, str], CellStats]:
    """(task, robot, planner) -> stats, in task, robot, planner order."""
    grouped = group(records, ("task", "robot", "planner"))
    tasks = _ordered({k[0] for k in grouped})
    robots = _ordered({k[1] for k in grouped}, ("panda", "ur5", "iiwa", "kmr_iiwa"))
    planners = _ordered({k[2] for k in grouped}, PLANNER_ORDER)
    return {(t, r, p): cell_stats(grouped[(t, r, p)]) for t in tasks for r in robots for p in planners
            if (t, r, p) in grouped}


def ratio(a: float, b: float) -> float:
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if b == 0:
        return math.inf if a > 0 else math.nan
    return a / b


def fmt(value: float, digits: int = 2, suffix: str = "") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return f"{value:.{digits}f}{suffix}"


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def hpp_ratios(stats: dict[tuple[str, str, str], CellStats]) -> list[list[str]]:
    """Rows (task, robot, ours, success rate ours/HPP, median time HPP/ours) where both ran."""
    rows = []
    for (task, robot, planner), s in stats.items():
        hpp = stats.get((task, robot, "hpp"))
        if planner not in OURS or hpp is None:
            continue
        rows.append([task, robot, planner, fmt(ratio(s.success_rate, hpp.success_rate)),
                     fmt(ratio(hpp.median_time, s.median_time))])
    return rows


def markdown_report(records: list[dict[str, Any]], figures: list[str], title: str = "Benchmark report") -> str:
    stats = cells(records)
    rows = []
    for (task, robot, planner), s in stats.items():
        failures = ", ".join(f"{n} {k}" for k, n in sorted(s.failures.items()))
        rows.append([task, robot, planner, str(s.runs), fmt(100 * s.success_rate, 0, " %"),
                     fmt(s.median_time), fmt(s.p90_time), fmt(s.mean_time_solved), fmt(s.median_iterations, 0),
                     fmt(s.median_path_length), fmt(s.mean_path_length), fmt(s.median_grasps, 0),
                     fmt(s.mean_grasps), failures or "-"])
    parts = [f"# {title}", "",
             f"{len(records)} runs. Median and p90 planning time and iterations are over all runs (a failed run "
             "counts with the time it used); path length and grasps over solved runs only; the means are over "
             "solved runs, as the thesis and the paper give them. Times in seconds. Iterations of hpp are its "
             "roadmap's node count (HPP reports no iteration count).", "",
             markdown_table(["task", "robot", "planner", "runs", "success", "median time", "p90 time",
                             "mean time (solved)", "median iterations (hpp: roadmap nodes)", "median path length",
                             "mean path length", "median grasps", "mean grasps", "not answered"],
                            rows)]
    failure_rows = [[task, robot, planner, str(n), cls] for (task, robot, planner), s in stats.items()
                    for cls, n in sorted(s.failure_classes.items(), key=lambda kv: -kv[1])]
    if failure_rows:
        parts += ["", "## Unsolved runs by failure class", "",
                  markdown_table(["task", "robot", "planner", "runs", "failure class"], failure_rows)]
    departure_rows = [[r["task"], r["robot"], str(r["robot_pose_id"]), str(r["seed"]), r["planner"],
                       "solved" if r["success"] else "unsolved", d["object"], str(d["stage"]), d["support"],
                       f"{100 * d['distance_m']:.1f} cm, {d['angle_deg']:.0f} deg", d["why"]]
                      for r in records for d in r.get("departures") or ()]
    if departure_rows:
        parts += ["", "## Placements of the planner's own (departures from the demonstration)", "",
                  markdown_table(["task", "robot", "pose", "seed", "planner", "run", "object", "stage", "support",
                                  "from the demonstrated", "why"], departure_rows)]
    ratios = hpp_ratios(stats)
    if ratios:
        parts += ["", "## HPP vs ours", "",
                  "success ratio = success rate ours / HPP; time ratio = median planning time HPP / ours "
                  "(> 1: ours is faster).", "",
                  markdown_table(["task", "robot", "ours", "success ratio", "time ratio"], ratios)]
    if figures:
        parts += ["", "## Figures", ""] + [f"![{Path(f).stem}]({f})" for f in figures]
    return "\n".join(parts) + "\n"


# --- figures ------------------------------------------------------------------------------------------

METRICS = {   # name -> (CellStats median field, lower, upper, axis label)
    "success_rate": ("success_rate", None, None, "success rate"),
    "planning_time": ("median_time", "p25_time", "p75_time", "planning time [s]"),
    "iterations": ("median_iterations", "p25_iterations", "p75_iterations", "iterations (hpp: roadmap nodes)"),
    "path_length": ("median_path_length", "p25_path_length", "p75_path_length", "path length"),
    "grasps": ("median_grasps", "p25_grasps", "p75_grasps", "number of grasps"),
}
# The thesis's and the ICRA 2023 paper's figure: these metrics, a row each, a panel per task.
PAPER_METRICS = ("success_rate", "planning_time", "path_length", "grasps")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _bars(ax, groups: list[Any], planners: list[str], value_of, metric: str) -> None:
    """Grouped bars: x = groups, one bar per planner; value_of(group, planner) -> CellStats | None."""
    mid, lo, hi, label = METRICS[metric]
    width = 0.8 / max(1, len(planners))
    x = np.arange(len(groups))
    for k, planner in enumerate(planners):
        vals, err_lo, err_hi = [], [], []
        for g in groups:
            s = value_of(g, planner)
            v = getattr(s, mid) if s is not None else math.nan
            vals.append(v)
            if lo is not None and s is not None and not math.isnan(v):
                err_lo.append(max(0.0, v - getattr(s, lo)))
                err_hi.append(max(0.0, getattr(s, hi) - v))
            else:
                err_lo.append(0.0)
                err_hi.append(0.0)
        ax.bar(x + (k - (len(planners) - 1) / 2) * width, np.nan_to_num(vals), width,
               yerr=[err_lo, err_hi] if lo is not None else None, capsize=2,
               color=PLANNER_COLORS.get(planner), label=planner)
    ax.set_xticks(x, [str(g) for g in groups])
    ax.set_ylabel(label)
    if metric == "success_rate":
        ax.set_ylim(0, 1.05)
    ax.grid(axis="y", alpha=0.3)


def _heading(fig, ax, title: str) -> None:
    """The figure's title, wrapped to its width (a one-column figure clipped it), and one legend
    under the panels. The figure is made with layout="constrained", which keeps both in it."""
    width_chars = max(20, int(fig.get_figwidth() * 72 / (12 * 0.55)))   # 12 pt title, ~0.55 em a character
    fig.suptitle("\n".join(textwrap.wrap(title, width_chars)), fontsize=12)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 4), fontsize=8, frameon=False)


def plot_summary(records: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    """One PNG per metric: a panel per task, robots on x, planners side by side."""
    plt = _pyplot()
    stats = cells(records)
    tasks = _ordered({k[0] for k in stats})
    planners = _ordered({k[2] for k in stats}, PLANNER_ORDER)
    paths = []
    for metric in METRICS:
        fig, axes = plt.subplots(1, len(tasks), figsize=(3.6 * len(tasks) + 0.8, 3.8), squeeze=False,
                                 layout="constrained")
        for ax, task in zip(axes[0], tasks):
            robots = _ordered({k[1] for k in stats if k[0] == task}, ("panda", "ur5", "iiwa", "kmr_iiwa"))
            _bars(ax, robots, planners, lambda r, p, t=task: stats.get((t, r, p)), metric)
            ax.set_title(task)
        _heading(fig, axes[0][0], METRICS[metric][3] + ("" if metric == "success_rate" else " (median, 25-75 %)"))
        path = out_dir / f"{metric}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return [plot_paper(stats, out_dir)] + paths


def plot_paper(stats: dict[tuple[str, str, str], CellStats], out_dir: Path) -> Path:
    """The paper's layout in one PNG: a row per metric of PAPER_METRICS, a column per task, robots
    on x, planners side by side."""
    plt = _pyplot()
    tasks = _ordered({k[0] for k in stats})
    planners = _ordered({k[2] for k in stats}, PLANNER_ORDER)
    fig, axes = plt.subplots(len(PAPER_METRICS), len(tasks), figsize=(3.4 * len(tasks) + 0.8, 2.6 * 4 + 0.6),
                             squeeze=False, layout="constrained")
    for row, metric in zip(axes, PAPER_METRICS):
        for ax, task in zip(row, tasks):
            robots = _ordered({k[1] for k in stats if k[0] == task}, ("panda", "ur5", "iiwa", "kmr_iiwa"))
            _bars(ax, robots, planners, lambda r, p, t=task: stats.get((t, r, p)), metric)
            ax.set_title(task, fontsize=9)
    _heading(fig, axes[0][0], "success rate; planning time, path length, grasps: median, 25-75 %")
    path = out_dir / "paper.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_per_pose(records: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    """One PNG per task x robot: success rate, planning time, iterations and path length per pose."""
    plt = _pyplot()
    paths = []
    for (task, robot), recs in sorted(group(records, ("task", "robot")).items()):
        by_pose = {k: cell_stats(v) for k, v in group(recs, ("robot_pose_id", "planner")).items()}
        poses = sorted({k[0] for k in by_pose})
        planners = _ordered({k[1] for k in by_pose}, PLANNER_ORDER)
        fig, axes = plt.subplots(2, 2, figsize=(max(7.0, 0.5 * len(poses) * len(planners) + 3), 6.0),
                                 layout="constrained")
        for ax, metric in zip(axes.flat, METRICS):
            _bars(ax, poses, planners, lambda pose, p, cells=by_pose: cells.get((pose, p)), metric)
            ax.set_xlabel("robot base pose")
            ax.set_title(METRICS[metric][3])
        _heading(fig, axes[0][0], f"{task}, {robot}: per robot base pose (median, 25-75 %)")
        path = out_dir / f"poses_{task}_{robot}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


# --- noise sweep -------------------------------------------------------------------------------------

def noise_of(record: dict[str, Any]) -> tuple[float, float] | None:
    params = record.get("params") or {}
    if not any(canonical_name(k) in NOISE_PARAMS for k in params):
        return None
    config = PlannerConfig().with_overrides(params)
    return config.sampling.translation_sigma, config.sampling.rotation_sigma


def is_noise_sweep(records: list[dict[str, Any]]) -> bool:
    return len({noise_of(r) for r in records} - {None}) > 1


def noise_grid(records: list[dict[str, Any]]):
    """(translations, rotations in rad, {(t, r): CellStats}) over the records with noise parameters."""
    grouped: dict[tuple[float, float], list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        key = noise_of(r)
        if key is not None:
            grouped[key].append(r)
    translations = sorted({k[0] for k in grouped})
    rotations = sorted({k[1] for k in grouped})
    return translations, rotations, {k: cell_stats(v) for k, v in grouped.items()}


def plot_noise(records: list[dict[str, Any]], out_dir: Path) -> Path:
    plt = _pyplot()
    translations, rotations, stats = noise_grid(records)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    panels = (("success_rate", "success rate", "viridis"), ("median_iterations", "median iterations", "magma_r"))
    for ax, (attr, title, cmap) in zip(axes, panels):
        grid = np.full((len(translations), len(rotations)), np.nan)
        counts = np.zeros_like(grid, dtype=int)
        for i, t in enumerate(translations):
            for j, r in enumerate(rotations):
                s = stats.get((t, r))
                if s is not None:
                    grid[i, j] = getattr(s, attr)
                    counts[i, j] = s.solved
        im = ax.imshow(grid, cmap=cmap, origin="lower", aspect="auto",
                       vmin=0 if attr == "success_rate" else None, vmax=1 if attr == "success_rate" else None)
        for i in range(len(translations)):
            for j in range(len(rotations)):
                s = stats.get((translations[i], rotations[j]))
                if s is not None:
                    text = (f"{s.solved}/{s.runs}" if attr == "success_rate" else fmt(grid[i, j], 0))
                    ax.text(j, i, text, ha="center", va="center", fontsize=8,
                            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "alpha": 0.7, "lw": 0})
        ax.set_xticks(range(len(rotations)), [f"{np.rad2deg(r):.3g}" for r in rotations])
        ax.set_yticks(range(len(translations)), [f"{t:.3g}" for t in translations])
        ax.set_xlabel("rotation noise [deg]")
        ax.set_ylabel("translation noise [m]")
        ax.set_title(title)
        fig.colorbar(im, ax=ax)
    tasks = sorted({f"{r['task']}/{r['robot']}" for r in records})
    fig.suptitle(f"demonstration noise sweep ({', '.join(tasks)}; {len(records)} runs)")
    fig.tight_layout()
    path = out_dir / "noise_heatmap.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def noise_markdown(records: list[dict[str, Any]], figure: str) -> str:
    translations, rotations, stats = noise_grid(records)
    rows = []
    for t in translations:
        for r in rotations:
            s = stats.get((t, r))
            if s is not None:
                rows.append([f"{t:g}", f"{np.rad2deg(r):.3g}", str(s.runs), fmt(100 * s.success_rate, 0, " %"),
                             fmt(s.median_iterations, 0), fmt(s.median_time)])
    return ("# Demonstration noise sweep\n\n"
            + markdown_table(["translation noise [m]", "rotation noise [deg]", "runs", "success",
                              "median iterations", "median time [s]"], rows)
            + f"\n\n![noise]({figure})\n")


def make_report(results_dir: str | Path, out_dir: str | Path | None = None, views: bool = True) -> list[Path]:
    """Write the figures, report.md and report.html for a sweep folder (or a results.jsonl); with
    `views`, also a 3-D page of one solved run per cell (`write_cell_views`). Returns the files."""
    results_dir = Path(results_dir)
    records = read_results(results_dir)
    if not records:
        raise ValueError(f"no benchmark records in {results_dir}"
                         + ("" if results_dir.suffix == ".jsonl" else "/results.jsonl"))
    base = results_dir.parent if results_dir.suffix == ".jsonl" else results_dir
    out = Path(out_dir) if out_dir else base / "report"
    out.mkdir(parents=True, exist_ok=True)
    if is_noise_sweep(records):
        fig = plot_noise(records, out)
        md = out / "report.md"
        md.write_text(noise_markdown(records, fig.name))
        return [fig, md]
    figures = plot_summary(records, out) + plot_per_pose(records, out)
    md = out / "report.md"
    md.write_text(markdown_report(records, [f.name for f in figures]))
    views = write_cell_views(records, out / VIEWS_DIR) if views else {}
    page = out / "report.html"
    page.write_text(html_report(records, [f.name for f in figures], views))
    def clean(v: Any) -> Any:   # strict JSON: NaN/inf -> null
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        return None if isinstance(v, float) and not math.isfinite(v) else v

    (out / "cells.json").write_text(json.dumps(
        [clean({"task": t, "robot": r, "planner": p, **vars(s)}) for (t, r, p), s in cells(records).items()],
        indent=1))
    return figures + [md, page, out / "cells.json"] + [out / VIEWS_DIR / f for f in views.values()]


# --- report.html and its 3-D pages -------------------------------------------------------------------

VIEWS_DIR = "views"


def _cell_file(task: str, robot: str, planner: str) -> str:
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in f"{Path(task).stem}_{robot}_{planner}") + ".html"


def write_cell_views(records: list[dict[str, Any]], out_dir: Path) -> dict[tuple[str, str, str], str]:
    """One 3-D page per cell of our planners: its first solved run (lowest pose, then seed) planned
    again. Records hold no path, so the run is repeated with its seed, parameters and time limit and
    at most its recorded iterations: the planner is deterministic given the seed, so it solves again
    at that count or the cell gets no page (said on stdout). HPP cells get none (its paths are not
    ours to re-create). Returns cell -> file name in out_dir. Its progress goes to stderr: a bar on a
    terminal, a line per page otherwise."""
    out: dict[tuple[str, str, str], str] = {}
    firsts = []
    for (_, _, planner), runs in group(records, ("task", "robot", "planner")).items():
        solved = sorted((r for r in runs if r.get("success")),
                        key=lambda r: (r.get("robot_pose_id", 0), r.get("seed", 0)))
        if planner in OURS and solved:
            firsts.append(solved[0])
    progress = ProgressBar(len(firsts))
    for r in firsts:
        task, robot, planner = r["task"], r["robot"], r["planner"]
        label = f"{task} {robot} {planner} pose {r.get('robot_pose_id', 0)} seed {r.get('seed', 0)}"
        outcome = None
        try:
            outcome = plan(PlanRequest(task, robot=robot, robot_pose_id=int(r.get("robot_pose_id", 0)),
                                       planner=planner, seed=int(r.get("seed", 0)),
                                       max_planning_time=float(r.get("max_time") or 60.0),
                                       max_iterations=max(1, int(r.get("iterations", 0))),
                                       config=PlannerConfig().with_overrides(r.get("params"))))
        except ValueError as exc:
            print(f"report: no 3-D page for {label}: {exc}")
        if outcome is not None and (not outcome.success or outcome.path is None):
            print(f"report: no 3-D page for {label}: planned again it did not solve ({outcome.message})")
        elif outcome is not None:
            name = _cell_file(task, robot, planner)
            write_plan_page(outcome.path, out_dir / name, title=label)
            out[(task, robot, planner)] = name
        progress.update({**r, "success": (task, robot, planner) in out,
                         "planning_time": outcome.planning_time if outcome is not None else 0.0})
    progress.finish()
    return out


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def html_report(records: list[dict[str, Any]], figures: list[str], views: dict[tuple[str, str, str], str],
                title: str = "Benchmark report") -> str:
    """report.md's tables and figures as one HTML page, with a 3-D page link per cell."""
    stats = cells(records)
    rows = []
    for cell, s in stats.items():
        failures = ", ".join(f"{n} {k}" for k, n in sorted(s.failures.items()))
        view = views.get(cell)
        link = f'<a href="{VIEWS_DIR}/{html.escape(view)}">3-D</a>' if view else "-"
        rows.append([html.escape(v) for v in cell] + [
            str(s.runs), fmt(100 * s.success_rate, 0, " %"), fmt(s.median_time), fmt(s.p90_time),
            fmt(s.median_iterations, 0), fmt(s.median_path_length), html.escape(failures or "-"), link])
    parts = [f"<h1>{html.escape(title)}</h1>",
             f"<p>{len(records)} runs. Planning time and iterations are over all runs (a failed run counts with "
             "the time it used); path length over solved runs only. Times in seconds. Iterations of hpp are its "
             "roadmap's node count. <em>3-D</em>: the first solved run of the cell, planned again, as an "
             "animated page.</p>",
             _html_table(["task", "robot", "planner", "runs", "success", "median time", "p90 time",
                          "median iterations", "median path length", "not answered", "view"], rows)]
    ratios = hpp_ratios(stats)
    if ratios:
        parts += ["<h2>HPP vs ours</h2>",
                  "<p>success ratio = success rate ours / HPP; time ratio = median planning time HPP / ours "
                  "(&gt; 1: ours is faster).</p>",
                  _html_table(["task", "robot", "ours", "success ratio", "time ratio"],
                              [[html.escape(c) for c in row] for row in ratios])]
    if figures:
        parts += ["<h2>Figures</h2>"] + [f'<p><img src="{html.escape(f)}" alt="{html.escape(Path(f).stem)}"></p>'
                                         for f in figures]
    style = ("body{font:14px sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}img{max-width:100%}")
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
            f"<style>{style}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n")


# --- planner table (`demo-planner bench-planner`) ----------------------------------------------------

def text_table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    line = lambda cells: "  ".join(c.ljust(w) if i < 3 else c.rjust(w)
                                   for i, (c, w) in enumerate(zip(cells, widths)))
    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(r) for r in rows])


def planner_table(records: list[dict[str, Any]], a: str = "demo_guided", b: str = "keypoint") -> tuple[str, str]:
    """(per-cell table, ratio table a/b) as aligned text: success, planning time, iterations, path
    length, time per iteration and where the time went (collision checking, IK, the rest)."""
    stats = cells(records)
    header = ["task", "robot", "planner", "runs", "success", "med t [s]", "p90 t [s]", "med iter",
              "med length", "ms/iter", "collision", "IK", "other"]
    rows = []
    for (task, robot, planner), s in stats.items():
        share = s.profile_share
        rows.append([task, robot, planner, str(s.runs), fmt(100 * s.success_rate, 0, "%"), fmt(s.median_time),
                     fmt(s.p90_time), fmt(s.median_iterations, 0), fmt(s.median_path_length),
                     fmt(1000 * s.time_per_iteration, 1),
                     *(fmt(100 * share[k], 0, "%") if k in share else "-" for k in ("collision", "ik", "other"))])
    ratio_rows = []
    for (task, robot, planner), s in stats.items():
        base, variant = split_variant(planner)
        # A planner against the other one; a variant against its plain planner, in the same run.
        against = base if variant is not None else (b if planner == a else None)
        other = stats.get((task, robot, against)) if against else None
        if other is None:
            continue
        ratio_rows.append([task, robot, f"{planner}/{against}",
                           fmt(ratio(s.median_iterations, other.median_iterations)),
                           fmt(ratio(s.median_time, other.median_time)),
                           fmt(ratio(s.success_rate, other.success_rate))])
    ratios = text_table(["task", "robot", "ratio", "med iter", "med time", "success"], ratio_rows) \
        if ratio_rows else ""
    return text_table(header, rows), ratios
