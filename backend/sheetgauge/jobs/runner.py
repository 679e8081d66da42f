"""The job runner inside the server: a pool of worker processes and a supervisor thread.

The supervisor starts the workers, replaces any that die (re-queuing the job a dead worker
was running, up to ``job_max_attempts`` runs), and kills workers whose job exceeds
``job_timeout_s`` (that job fails with code ``timeout``). At start-up every job still
``running`` in the database was cut off by a crash and is re-queued or failed.

With ``workers = 0`` jobs run in a thread of the server process (tests and debugging
only: no timeout, no crash isolation).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import signal
import threading

from sqlalchemy.orm import Session, sessionmaker

from sheetgauge.jobs import lifecycle
from sheetgauge.jobs.tasks import TaskContext, available_kinds
from sheetgauge.jobs.worker import execute, worker_main
from sheetgauge.settings import Settings
from sheetgauge.store.imagestore import ImageStore

log = logging.getLogger("sheetgauge.jobs")


class JobRunner:
    def __init__(self, settings: Settings, sessions: sessionmaker[Session]):
        self.settings = settings
        self.sessions = sessions
        self._ctx = mp.get_context("spawn")
        self._inline_wake = threading.Event()
        # One pipe per worker: the server writes a byte to wake it (non-blocking; a full
        # pipe already means "wake up"). Pipes, unlike mp.Queue, need no semaphores.
        self._pipes: list[tuple | None] = [None] * settings.workers
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._procs: list[mp.process.BaseProcess | None] = [None] * settings.workers
        self._lock = threading.Lock()
        self.started = threading.Event()

    # -- public ---------------------------------------------------------------------
    def start(self) -> None:
        for job_id, outcome in lifecycle.recover_interrupted(self.sessions):
            log.warning("job %s was interrupted by a server stop: %s", job_id, outcome)
        target = self._supervise if self.settings.workers > 0 else self._run_inline
        self._thread = threading.Thread(target=target, name="sheetgauge-jobs", daemon=True)
        self._thread.start()
        self.started.wait(timeout=30)

    def notify(self) -> None:
        """A job was queued: wake idle workers now instead of at their next poll."""
        self._inline_wake.set()
        for pipe in list(self._pipes):
            if pipe is None:
                continue
            try:
                os.write(pipe[1].fileno(), b"!")
            except (BlockingIOError, OSError, ValueError):
                pass

    def worker_pids(self) -> list[int]:
        with self._lock:
            return [p.pid for p in self._procs if p is not None and p.is_alive()]

    def stop(self, timeout_s: float = 10.0) -> None:
        self._stop.set()
        self.notify()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
        with self._lock:
            procs = [p for p in self._procs if p is not None]
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)
            if p.is_alive():
                p.kill()
                p.join(timeout=5)
            # A graceful stop does not count as an attempt.
            lifecycle.requeue_jobs_of_worker(self.sessions, p.pid, "the server was stopped", refund=True)
        for i, pipe in enumerate(self._pipes):
            if pipe is not None:
                pipe[0].close()
                pipe[1].close()
                self._pipes[i] = None

    # -- internals --------------------------------------------------------------------
    def _spawn(self, slot: int) -> mp.process.BaseProcess:
        old = self._pipes[slot]
        if old is not None:
            old[0].close()
            old[1].close()
        reader, writer = self._ctx.Pipe(duplex=False)
        os.set_blocking(writer.fileno(), False)
        self._pipes[slot] = (reader, writer)
        p = self._ctx.Process(
            target=worker_main,
            args=(self.settings.model_dump_json(), reader, os.getpid()),
            name=f"sheetgauge-worker-{slot}",
            daemon=True,
        )
        p.start()
        return p

    def _supervise(self) -> None:
        # Workers are spawned from this thread only: PR_SET_PDEATHSIG fires when the
        # *thread* that created a child exits, and this thread lives as long as the runner.
        with self._lock:
            for i in range(len(self._procs)):
                self._procs[i] = self._spawn(i)
        self.started.set()
        while not self._stop.wait(0.25):
            try:
                self._check_workers()
                self._check_timeouts()
            except Exception:  # keep supervising; the database may be briefly busy
                log.exception("job supervisor check failed")

    def _check_workers(self) -> None:
        for i, p in enumerate(list(self._procs)):
            if p is None or p.is_alive() or self._stop.is_set():
                continue
            reason = f"worker process {p.pid} died (exit code {p.exitcode}) while running this job"
            for job_id, outcome in lifecycle.requeue_jobs_of_worker(self.sessions, p.pid, reason):
                log.warning("job %s: %s -> %s", job_id, reason, outcome)
            with self._lock:
                self._procs[i] = self._spawn(i)
            self.notify()

    def _check_timeouts(self) -> None:
        pids = set(self.worker_pids())
        for job_id, pid in lifecycle.fail_timed_out(self.sessions, pids, self.settings.job_timeout_s):
            log.warning("job %s timed out; killing worker %s", job_id, pid)
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def _run_inline(self) -> None:
        ctx = TaskContext(self.settings, self.sessions, ImageStore(self.settings.images_dir))
        kinds = available_kinds(self.settings)
        self.started.set()
        while not self._stop.is_set():
            claimed = lifecycle.claim_next(self.sessions, os.getpid(), list(kinds))
            if claimed is None:
                self._inline_wake.wait(self.settings.worker_poll_s)
                self._inline_wake.clear()
                continue
            execute(ctx, claimed, kinds)
