"""A sweep's runs several at once (``ops.workers``): the results come back in the sweep's
order whatever finished first, at most N run at once, the next starts once the one before has
settled, and Ctrl-C (or a run that reports itself interrupted) stops every running one, keeps
what finished and starts nothing more. The worker processes themselves: a result, a SIGINT
that interrupts the job, a worker that dies."""

from __future__ import annotations

import os
import signal
import time

import pytest

from dfcoa_net.ops.workers import (
    Done,
    Lost,
    SweepOptions,
    WorkerPool,
    in_order,
    run_jobs,
)

FAST = SweepOptions(workers=2, poll_s=0.001, stop_timeout_s=1.0)


class FakeTask:
    """A job that finishes after ``polls`` looks at it, with ``result``."""

    def __init__(self, log: list, job, polls: int, result, settle_polls: int = 0,
                 finishes_when_interrupted: bool = False):
        self.log, self.job, self.polls, self._result = log, job, polls, result
        self.settle_polls, self.on_interrupt = settle_polls, finishes_when_interrupted
        self.interrupted = self.killed = False

    def done(self) -> bool:
        self.polls -= 1
        return self.polls < 0

    def settled(self) -> bool:
        self.settle_polls -= 1
        return self.settle_polls < 0 or self.polls < 0

    def result(self):
        return self._result

    def interrupt(self) -> None:
        self.interrupted = True
        self.log.append(("interrupt", self.job))
        self.polls = -1
        if not self.on_interrupt:
            self._result = Lost()

    def wait(self, timeout_s: float) -> bool:
        return self.polls < 0

    def kill(self) -> None:
        self.killed = True


def _sweep(spec: dict, opts: SweepOptions = FAST, jobs=None):
    """Run jobs 0..n-1 whose tasks ``spec[job]`` describes; returns (results by job in the
    order they finished, the event log, the tasks)."""
    log, tasks, finished = [], {}, {}
    running = set()

    def start(job):
        running.add(job)
        log.append(("start", job, len(running)))
        kw = spec[job]
        tasks[job] = FakeTask(log, job, **kw)
        return tasks[job]

    def on_done(job, result):
        running.discard(job)
        log.append(("done", job))
        finished[job] = result

    run_jobs(jobs if jobs is not None else sorted(spec), start, on_done, opts)
    return finished, log, tasks


def test_results_are_in_the_sweeps_order_whatever_finished_first():
    # job 0 is the slowest: 1, 2 and 3 finish before it
    spec = {0: {"polls": 40, "result": "r0"}, 1: {"polls": 1, "result": "r1"},
            2: {"polls": 1, "result": "r2"}, 3: {"polls": 1, "result": "r3"}}
    finished, log, _ = _sweep(spec)
    assert [e[1] for e in log if e[0] == "done"][-1] == 0
    assert in_order(finished) == ["r0", "r1", "r2", "r3"]
    # started in the sweep's order, never more than two at once
    assert [e[1] for e in log if e[0] == "start"] == [0, 1, 2, 3]
    assert max(e[2] for e in log if e[0] == "start") == 2


def test_one_worker_runs_one_after_the_other():
    spec = {k: {"polls": 3, "result": k} for k in range(3)}
    _, log, _ = _sweep(spec, SweepOptions(workers=1, poll_s=0.001))
    assert [e[:2] for e in log] == [("start", 0), ("done", 0), ("start", 1), ("done", 1),
                                    ("start", 2), ("done", 2)]


def test_the_next_run_waits_until_the_one_before_has_settled():
    spec = {0: {"polls": 50, "result": 0, "settle_polls": 20}, 1: {"polls": 1, "result": 1}}
    _, log, tasks = _sweep(spec)
    assert [e[1] for e in log if e[0] == "start"] == [0, 1]
    assert tasks[0].settle_polls < 0  # job 1 started only after job 0 said so


def test_an_interrupted_run_stops_the_sweep_and_keeps_what_finished():
    # job 1 is interrupted (Ctrl-C reached its worker); job 0 finishes while the sweep stops,
    # job 2 has not finished and is interrupted; job 3 never starts
    spec = {0: {"polls": 100, "result": "r0", "finishes_when_interrupted": True},
            1: {"polls": 2, "result": Lost()}, 2: {"polls": 100, "result": "r2"},
            3: {"polls": 1, "result": "r3"}}
    log, tasks, finished = [], {}, {}

    def start(job):
        tasks[job] = FakeTask(log, job, **spec[job])
        return tasks[job]

    with pytest.raises(KeyboardInterrupt):
        run_jobs(range(4), start, lambda j, r: finished.__setitem__(j, r),
                 SweepOptions(workers=3, poll_s=0.001))
    assert 3 not in tasks
    assert in_order(finished) == ["r0"]  # finished before the interrupt reached it
    assert tasks[0].interrupted and tasks[2].interrupted and not tasks[1].interrupted


def test_ctrl_c_in_the_parent_interrupts_every_running_run():
    log, tasks, finished = [], {}, {}

    def start(job):
        if job == 2:
            raise KeyboardInterrupt  # Ctrl-C while the third run was being set up
        tasks[job] = FakeTask(log, job, polls=10**6, result=job)
        return tasks[job]

    with pytest.raises(KeyboardInterrupt):
        run_jobs(range(4), start, lambda j, r: finished.__setitem__(j, r),
                 SweepOptions(workers=3, poll_s=0.001))
    assert sorted(tasks) == [0, 1] and all(t.interrupted for t in tasks.values())
    assert finished == {}


def test_a_run_that_does_not_stop_is_killed():
    class Stuck(FakeTask):
        def interrupt(self) -> None:
            self.interrupted = True

        def wait(self, timeout_s: float) -> bool:
            return False

    stuck = {}

    def start(job):
        if job == 1:
            raise KeyboardInterrupt
        stuck[job] = Stuck([], job, polls=10**6, result=job)
        return stuck[job]

    with pytest.raises(KeyboardInterrupt):
        run_jobs(range(2), start, lambda j, r: None, FAST)
    assert stuck[0].interrupted and stuck[0].killed


def test_a_task_done_in_this_process():
    d = Done(3)
    assert d.done() and d.settled() and d.wait(0.0) and d.result() == 3


def test_workers_must_be_at_least_one():
    with pytest.raises(ValueError, match="--workers 0"):
        SweepOptions(workers=0)


# the real worker processes (spawned: a fresh interpreter each, about a second)

def test_a_pool_runs_jobs_in_worker_processes_and_reuses_them():
    pool = WorkerPool(abs, 2)
    try:
        results = {}
        run_jobs([-1, -2, -3], lambda j: pool.submit(j),
                 lambda j, r: results.__setitem__(j, r), SweepOptions(workers=2, poll_s=0.01))
        assert results == {-1: 1, -2: 2, -3: 3}
        assert len(pool._all) == 2  # the third job went to a worker already there
    finally:
        pool.close(10.0)
    assert pool._all == []


def test_sigint_interrupts_the_job_and_a_dead_worker_is_a_lost_job():
    pool = WorkerPool(time.sleep, 2)
    try:
        # both workers up and waiting for a job (a SIGINT during its start-up is no job's)
        warm = [pool.submit(0.0), pool.submit(0.0)]
        assert all(t.wait(60.0) and t.result() is None for t in warm)
        sleeping, dying = pool.submit(60), pool.submit(60)
        time.sleep(0.3)
        assert not sleeping.done()
        end = time.monotonic() + 30
        while not sleeping.done() and time.monotonic() < end:
            sleeping.interrupt()  # until the worker is up and in the job
            time.sleep(0.2)
        assert sleeping.result() == Lost()
        os.kill(dying._worker[0].pid, signal.SIGKILL)
        assert dying.wait(10.0) and dying.result() == Lost(-signal.SIGKILL)
        # the interrupted worker takes the next job; the dead one is replaced
        assert pool.submit(0.0).wait(30.0)
    finally:
        pool.close(10.0)
