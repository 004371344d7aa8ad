"""A sweep's runs, several at once (``experiment --workers N``, docs/design.md section 8).

``run_jobs`` starts the jobs in the sweep's order, at most ``workers`` at a time, and hands
each result to ``on_done`` as it finishes; the caller keeps the results by the job's place in
the sweep (``in_order``), so its tables are the sequential sweep's whatever finished first.
A job is started by the caller's ``start``, which returns a task: ``Done`` (it ran in this
process) or a ``WorkerPool`` task (it runs in a worker process).

A ``WorkerPool`` worker is a fresh interpreter (multiprocessing's ``spawn``: nothing of this
process is inherited but the job), which runs one job at a time and keeps its process for the
next; the parent signals and stops each by its own pid. Its first SIGINT is a
``KeyboardInterrupt`` in the job (a fleet's supervisor then stops its fleet), and later ones
are ignored, so a Ctrl-C from the terminal and the parent's own SIGINT do not interrupt that
clean stop. Ctrl-C, or a job that reports itself interrupted (``Lost()``), stops the sweep:
every running task is interrupted, waited for up to ``stop_timeout_s`` (a job that finished
meanwhile is kept; one interrupted, or whose worker died, is not), killed after it; then
``KeyboardInterrupt`` goes on to the caller.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class SweepOptions:
    """How a sweep runs: ``workers`` runs at once (1: one after the other, in this process);
    how often the parent looks at its workers; how long a worker may take to stop its run
    after Ctrl-C before it is killed (its fleet then stops on the parent-death signal)."""

    workers: int = 1
    poll_s: float = 0.1
    stop_timeout_s: float = 120.0

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"--workers {self.workers}: at least 1")


@dataclass(frozen=True)
class Lost:
    """A job without a result: interrupted (``exitcode`` None), or its worker process died
    (with ``exitcode``)."""

    exitcode: int | None = None


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a sweep; ``rows``: the runs that finished, in the sweep's order (its
    tables hold them)."""

    def __init__(self, rows: list):
        super().__init__()
        self.rows = rows


class Done:
    """A task that already finished (its job ran in this process)."""

    def __init__(self, result):
        self._result = result

    def done(self) -> bool:
        return True

    def settled(self) -> bool:
        return True

    def result(self):
        return self._result

    def interrupt(self) -> None:
        pass

    def wait(self, timeout_s: float) -> bool:
        return True

    def kill(self) -> None:
        pass


def in_order(results: dict[int, object]) -> list:
    """The results kept so far, by their job's place in the sweep."""
    return [results[k] for k in sorted(results)]


def _lost(proc) -> Lost:
    """A worker that died: by SIGINT (between two jobs, or exit 130) an interruption, else
    its exit code."""
    code = proc.exitcode
    return Lost(None if code in (130, -signal.SIGINT) else -1 if code is None else code)


def _interrupted(result) -> bool:
    return isinstance(result, Lost) and result.exitcode is None


def run_jobs(jobs: Iterable, start: Callable, on_done: Callable, opts: SweepOptions) -> None:
    """``start(job)`` for every job in order, at most ``opts.workers`` running, the next only
    once the one started last has ``settled()`` (a fleet: its start-up is over); then
    ``on_done(job, result)`` as each finishes. See the module docstring for Ctrl-C."""
    queue, running = list(jobs), []
    try:
        while queue or running:
            idle = True
            for item in [r for r in running if r[1].done()]:
                running.remove(item)
                idle = False
                if _interrupted(item[1].result()):
                    raise KeyboardInterrupt
                on_done(item[0], item[1].result())
            if queue and len(running) < opts.workers and all(
                    t.settled() for _, t in running[-1:]):
                job = queue.pop(0)
                running.append((job, start(job)))
                idle = False
            if idle:
                time.sleep(opts.poll_s)
    except BaseException:
        _stop(running, on_done, opts)
        raise


def sweep(jobs: Iterable, start: Callable, on_done: Callable, opts: SweepOptions,
          done: dict[int, object], pool: WorkerPool | None) -> list:
    """``run_jobs``, then the results ``on_done`` kept in ``done``, in the sweep's order; Ctrl-C
    raises ``SweepInterrupted`` with those that finished. The pool (if any) is closed."""
    try:
        run_jobs(jobs, start, on_done, opts)
    except KeyboardInterrupt as exc:
        raise SweepInterrupted(in_order(done)) from exc
    finally:
        if pool is not None:
            pool.close(opts.stop_timeout_s)
    return in_order(done)


def _stop(running: list, on_done: Callable, opts: SweepOptions) -> None:
    for _, task in running:
        task.interrupt()
    end = time.monotonic() + opts.stop_timeout_s
    try:
        for job, task in running:
            if task.wait(max(0.0, end - time.monotonic())):
                if not isinstance(task.result(), Lost):  # it finished before the interrupt
                    on_done(job, task.result())
            else:
                task.kill()
    except KeyboardInterrupt:  # Ctrl-C again: stop at once
        for _, task in running:
            task.kill()
        raise


class WorkerPool:
    """Up to ``size`` worker processes, each running ``fn(job)`` (a module-level function:
    it is pickled) for one job at a time."""

    def __init__(self, fn: Callable, size: int):
        from dfcoa_net.fleet import warm_kernels

        warm_kernels()  # compiled (or loaded) once here, not by several workers at once
        self._ctx = multiprocessing.get_context("spawn")
        self._fn, self._size = fn, size
        self._idle: list = []
        self._all: list = []

    def submit(self, job, settled: Callable[[], bool] | None = None) -> _Task:
        """Send ``job`` to an idle worker (a new one while there are fewer than ``size``);
        ``settled``: when the next job may start beside it (default: at once)."""
        while self._idle and not self._idle[-1][0].is_alive():
            self._idle.pop()
        if not self._idle and sum(p.is_alive() for p, _ in self._all) >= self._size:
            raise RuntimeError("every worker is busy")
        worker = self._idle.pop() if self._idle else self._spawn()
        worker[1].send(job)
        return _Task(self, worker, settled)

    def _spawn(self):
        mine, theirs = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker_main, args=(self._fn, theirs), daemon=True,
                                 name=f"sweep-worker-{len(self._all) + 1}")
        proc.start()
        theirs.close()
        self._all.append((proc, mine))
        return proc, mine

    def close(self, timeout_s: float) -> None:
        """Ask every worker to leave, wait up to ``timeout_s``, kill any still there."""
        for proc, conn in self._all:
            try:
                if proc.is_alive():
                    conn.send(None)
            except OSError:
                pass
        end = time.monotonic() + timeout_s
        for proc, conn in self._all:
            proc.join(max(0.0, end - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(5.0)
            conn.close()
        self._all, self._idle = [], []


class _Task:
    """One job in a worker: finished once its result arrived or its worker died."""

    _PENDING = object()

    def __init__(self, pool: WorkerPool, worker, settled):
        self._pool, self._worker, self._settled = pool, worker, settled
        self._result = self._PENDING

    def done(self) -> bool:
        if self._result is self._PENDING:
            proc, conn = self._worker
            try:
                if conn.poll():
                    self._result = conn.recv()
                    self._pool._idle.append(self._worker)
                elif not proc.is_alive():
                    self._result = _lost(proc)
            except (EOFError, OSError):  # it died: its end of the pipe closed
                proc.join(5.0)
                self._result = _lost(proc)
        return self._result is not self._PENDING

    def settled(self) -> bool:
        return self._settled is None or self.done() or self._settled()

    def result(self):
        return self._result

    def interrupt(self) -> None:
        proc = self._worker[0]
        if not self.done() and proc.is_alive():
            try:
                os.kill(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass

    def wait(self, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while not self.done() and time.monotonic() < end:
            time.sleep(0.05)
        return self.done()

    def kill(self) -> None:
        proc = self._worker[0]
        if proc.is_alive():
            proc.kill()
            proc.join(5.0)


def _interrupt_once(_signum, _frame) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def _worker_main(fn: Callable, conn) -> None:
    """A worker's loop: a job in, its result out, until ``None`` or the parent is gone."""
    signal.signal(signal.SIGINT, _interrupt_once)
    try:
        while (job := conn.recv()) is not None:
            # armed again for each job: a process started with SIGINT ignored would ignore
            # its own supervisor's stop
            signal.signal(signal.SIGINT, _interrupt_once)
            try:
                result = fn(job)
            except KeyboardInterrupt:
                result = Lost()
            conn.send(result)
    except KeyboardInterrupt:
        sys.exit(130)
    except (EOFError, OSError):
        pass
