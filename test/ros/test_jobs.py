"""The planner node's job queue on its own (no ROS): capacity while the worker is taking a job."""

from __future__ import annotations

import threading

import pytest

from demo_planner_ros.ros.jobs import JobQueue, PlanJob, QueueFull


def test_a_job_the_worker_has_not_taken_yet_is_not_counted_as_waiting():
    release = threading.Event()
    started = []
    queue = JobQueue(run=lambda job: (started.append(job.id), release.wait(5)),
                     finish=lambda job: job.done.set(), max_pending=1)
    jobs = [PlanJob(id=queue.next_id(), task="shelf_1", robot="panda", robot_pose_id=0, planner="keypoint")
            for _ in range(3)]
    # Holding the queue's lock keeps the worker from taking the first job: the window in which the
    # node used to refuse the second request as "queue full".
    with queue._cond:
        assert queue.submit(jobs[0]) == 0
        assert queue.submit(jobs[1]) == 1
        with pytest.raises(QueueFull, match="a job is starting and 1 job"):
            queue.submit(jobs[2])
    release.set()
    assert jobs[0].done.wait(5) and jobs[1].done.wait(5)
    assert started == [jobs[0].id, jobs[1].id]
    assert queue.shutdown()
