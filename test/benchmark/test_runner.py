"""The benchmark runner: sweep expansion, isolated jobs with a hard limit, results.jsonl, --resume, and
the Dask executor against the local one. Tiny sweeps: shelf_1 / panda / pose 1 / keypoint (~1 s a run;
unlike pose 0, pose 1 gives seed-dependent iterations and path lengths, so comparing executors means
something)."""

from __future__ import annotations

import json
import time

import pytest

from demo_planner_ros import cli
from demo_planner_ros.benchmark.executors import LocalExecutor
from demo_planner_ros.benchmark.job import TEST_HOOKS_ENV
from demo_planner_ros.benchmark.records import RECORD_KEYS, read_results
from demo_planner_ros.benchmark.runner import SweepConfig, expand, parse_int_set, run_sweep

TINY = ["--tasks", "shelf_1", "--robots", "panda", "--planners", "keypoint", "--poses", "1", "--max-time", "20"]
COMPARED = ("task", "robot", "robot_pose_id", "seed", "planner", "success", "iterations", "path_length",
            "num_grasps", "message")


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    """A real 2-run sweep through the CLI (seeds 1-2)."""
    out = tmp_path_factory.mktemp("sweep")
    assert cli.main(["bench", *TINY, "--seeds", "1-2", "--out", str(out)]) == 0
    return out


def test_parse_int_set():
    assert parse_int_set("0-3,7,5-5") == [0, 1, 2, 3, 5, 7]
    with pytest.raises(ValueError):
        parse_int_set("3-1")


def test_expand_skips_invalid_combinations_with_notes_and_orders_seeds_outermost():
    notes: list[str] = []
    config = SweepConfig(tasks=["shelf_1", "waiter", "tunnel"], robots=["panda", "kmr_iiwa"],
                         planners=["keypoint"], poses=[0, 1, 10], seeds=[1, 2], max_time=5.0)
    specs = expand(config, notes)
    text = "\n".join(notes)
    assert "fixed-base task: mobile robot kmr_iiwa" in text
    assert "task waiter needs a mobile robot: fixed-base robot panda skipped" in text
    assert "pose ids 10 out of range" in text
    # seeds x poses {0, 1} x (shelf_1/panda, tunnel/panda, waiter/kmr_iiwa)
    assert len(specs) == 2 * 2 * 3
    assert {(s.task, s.robot) for s in specs} == {("shelf_1", "panda"), ("tunnel", "panda"), ("waiter", "kmr_iiwa")}
    # Seeds outermost: the first half of the sweep is all of seed 1.
    assert [s.seed for s in specs] == [1] * 6 + [2] * 6
    with pytest.raises(ValueError, match="unknown planner"):
        expand(SweepConfig(tasks=["shelf_1"], robots=["panda"], planners=["rrt_magic"], poses=[0], seeds=[1]))


def test_sweep_writes_one_record_per_run(tiny_sweep):
    lines = (tiny_sweep / "results.jsonl").read_text().splitlines()
    assert len(lines) == 2
    records = [json.loads(line) for line in lines]
    for r in records:
        assert set(RECORD_KEYS) <= set(r)
        assert r["success"] is True and r["status"] == "ok"
        assert r["path_length"] > 0 and r["num_grasps"] == 1
        assert 0 < r["planning_time"] < 20
        assert set(r["profile"]) >= {"collision_s", "ik_s", "other_s"}
    assert sorted(r["seed"] for r in records) == [1, 2]


def test_a_record_keeps_the_planners_warnings():
    """gtamp_shelf_1's mustard bottle jumps 6 cm at rest in the recording: the planner warns, and the
    benchmark record says so, as the plan command does."""
    from demo_planner_ros.benchmark.job import run_spec
    from demo_planner_ros.benchmark.records import RunSpec

    record = run_spec(RunSpec("gtamp_shelf_1", "panda", 1, 1, "keypoint", 30.0))
    assert record["success"]
    assert any("mustard_bottle' moves 6.0 cm" in w for w in record["warnings"]), record["warnings"]


def test_resume_skips_done_runs(tiny_sweep, tmp_path):
    out = tmp_path / "resume"
    out.mkdir()
    (out / "results.jsonl").write_text((tiny_sweep / "results.jsonl").read_text() + '{"task": "shel')  # cut line
    # Without --resume an existing sweep is refused rather than mixed.
    assert cli.main(["bench", *TINY, "--seeds", "1-3", "--out", str(out)]) == 2
    assert cli.main(["bench", *TINY, "--seeds", "1-3", "--out", str(out), "--resume"]) == 0
    records = read_results(out)
    assert sorted(r["seed"] for r in records) == [1, 2, 3]   # only seed 3 ran; the cut line is skipped


def test_hung_and_crashed_planners_are_recorded_not_fatal(tmp_path, monkeypatch):
    monkeypatch.setenv(TEST_HOOKS_ENV, "1")
    config = SweepConfig(tasks=["shelf_1"], robots=["panda"], planners=["_hang", "_crash", "keypoint"],
                         poses=[0], seeds=[1], max_time=1.0, grace=4.0)
    specs = expand(config)
    start = time.monotonic()
    result = run_sweep(specs, tmp_path, LocalExecutor(workers=2))
    elapsed = time.monotonic() - start
    by_planner = {r["planner"]: r for r in read_results(tmp_path)}
    assert set(by_planner) == {"_hang", "_crash", "keypoint"} and len(result.records) == 3
    hang = by_planner["_hang"]
    assert hang["success"] is False and hang["status"] == "timeout" and "killed after" in hang["message"]
    # Killed at max_time + grace = 5 s, not before. The grace covers a worker's start-up (imports and
    # scene), which took over 1 s on a 3-5x slower machine (2026-12-17).
    assert 4.9 < hang["planning_time"] < 15.0
    assert by_planner["_crash"]["status"] == "crashed" and "SIGABRT" in by_planner["_crash"]["message"]
    # The sweep went on: the run after them planned and answered. Whether it solved within the 1 s
    # limit depends on the machine (not on a 3-5x slower one, 2026-12-17), so that is not asked.
    assert by_planner["keypoint"]["status"] == "ok" and by_planner["keypoint"]["planning_time"] > 0
    assert elapsed < 30                                       # the hung run did not hold the sweep up


def test_test_planners_need_the_hook(monkeypatch):
    monkeypatch.delenv(TEST_HOOKS_ENV, raising=False)
    with pytest.raises(ValueError, match="unknown planner"):
        expand(SweepConfig(tasks=["shelf_1"], robots=["panda"], planners=["_hang"], poses=[0], seeds=[1]))


def test_dask_executor_matches_local(tiny_sweep, tmp_path):
    distributed = pytest.importorskip("distributed")
    local = {r["seed"]: r for r in read_results(tiny_sweep)}
    with distributed.LocalCluster(host="127.0.0.1", n_workers=1, threads_per_worker=2, processes=True,
                                  dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        assert cli.main(["bench", *TINY, "--seeds", "1-2", "--out", str(tmp_path), "--scheduler", address]) == 0
    remote = {r["seed"]: r for r in read_results(tmp_path)}
    assert set(remote) == {1, 2}
    for seed in (1, 2):
        assert {k: remote[seed][k] for k in COMPARED} == {k: local[seed][k] for k in COMPARED}



def test_a_variant_runs_its_planner_with_its_parameters_beside_the_plain_one():
    config = SweepConfig.parse("shelf_1", "panda", "keypoint,keypoint@coarse", "0", "1", 5.0,
                               params={"shortcut_attempts": 10}, variants=["coarse:resolution=0.02,extend_step=0.3"])
    specs = expand(config)
    assert [s.planner for s in specs] == ["keypoint", "keypoint@coarse"]
    assert specs[0].params == {"shortcut_attempts": 10}
    assert specs[1].params == {"shortcut_attempts": 10, "resolution": "0.02", "extend_step": "0.3"}  # as --param
    assert specs[0].key != specs[1].key                  # --resume tells them apart
    with pytest.raises(ValueError, match="no --variant named 'fine'"):
        expand(SweepConfig.parse("shelf_1", "panda", "keypoint@fine", "0", "1", 5.0))
    # A list setting's commas stay in its value.
    listed = SweepConfig.parse("shelf_1", "panda", "keypoint@short", "0", "1", 5.0,
                               variants=["short:transitions.approach_shares=1,0.5,0.25,extend_step=0.3"])
    assert listed.variants["short"] == {"transitions.approach_shares": "1,0.5,0.25", "extend_step": "0.3"}
    with pytest.raises(ValueError, match="expected NAME:PARAM=VALUE"):
        SweepConfig.parse("shelf_1", "panda", "keypoint", "0", "1", 5.0, variants=["resolution=0.02"])
