"""A worker process: claims queued jobs from the database and runs them one at a time.

Workers are started with the ``spawn`` method by the runner's supervisor thread. A worker
dies with its server (``PR_SET_PDEATHSIG`` plus a parent check between jobs), and all its
writes are fenced by the job's claim token, so a worker cut off mid-job loses nothing: the
supervisor (or the next server start) re-queues the job.
"""

from __future__ import annotations

import ctypes
import logging
import os
import select
import signal
import traceback

from sheetgauge.gcpause import gc_paused
from sheetgauge.jobs import lifecycle
from sheetgauge.jobs.errors import domain_error_code
from sheetgauge.jobs.tasks import TaskContext, TaskError, available_kinds
from sheetgauge.settings import Settings
from sheetgauge.store.db import make_engine, make_sessionmaker
from sheetgauge.store.imagefile import ImageError
from sheetgauge.store.imagestore import ImageStore

log = logging.getLogger("sheetgauge.jobs")

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:  # not Linux: the parent check between jobs still applies
        pass


def execute(ctx: TaskContext, claimed: lifecycle.ClaimedJob, kinds: dict) -> str:
    """Run one claimed job and record its outcome; returns the final status.

    The cyclic collector is paused for a measurement job (``sheetgauge.gcpause``): its
    record (~10^5 lists for a large part) is built, stored and dropped without a
    collection walking it, then, once the job's objects are freed, the collector runs as
    before. Other kinds (a calibration runs for seconds, its record is small) keep it."""
    if claimed.kind != "measurement":
        return _execute(ctx, claimed, kinds)
    with gc_paused():
        return _execute(ctx, claimed, kinds)


def _execute(ctx: TaskContext, claimed: lifecycle.ClaimedJob, kinds: dict) -> str:
    task = kinds.get(claimed.kind)
    try:
        if task is None:
            raise TaskError("unknown_job_kind", f"no task for job kind {claimed.kind!r}")
        result = task(ctx, claimed.record_id, claimed.params)
    except TaskError as exc:
        lifecycle.finish_failed(ctx.sessions, claimed, exc.code, exc.message)
        return "failed"
    except ImageError as exc:
        lifecycle.finish_failed(ctx.sessions, claimed, exc.code, exc.message)
        return "failed"
    except Exception as exc:
        code = domain_error_code(exc)
        if code is None:  # a bug: fail the job with the reason, log it, keep the worker alive
            log.error("job %s (%s) crashed:\n%s", claimed.id, claimed.kind, traceback.format_exc())
            lifecycle.finish_failed(
                ctx.sessions, claimed, "internal_error", f"internal error: {type(exc).__name__}: {exc}"
            )
            return "failed"
        # the core's way of saying "this input cannot be measured", with a reason
        lifecycle.finish_failed(ctx.sessions, claimed, code, str(exc) or type(exc).__name__)
        return "failed"
    try:
        lifecycle.finish_done(ctx.sessions, claimed, result)
    except Exception as exc:  # e.g. a result the database cannot store
        log.error("job %s: storing the result failed:\n%s", claimed.id, traceback.format_exc())
        lifecycle.finish_failed(
            ctx.sessions, claimed, "internal_error", f"the result could not be stored: {type(exc).__name__}: {exc}"
        )
        return "failed"
    return "done"


def _wait_for_wake(fd: int, timeout_s: float) -> None:
    ready, _, _ = select.select([fd], [], [], timeout_s)
    if ready:
        try:
            os.read(fd, 4096)  # drain: many notifications are one wake-up
        except (BlockingIOError, OSError):
            pass


def _report_finished(events_fd: int | None, record_id) -> None:
    """Tell the server this record's job finished (its waiters wake now). Best effort:
    a full pipe is dropped, the waiters re-read the record every second anyway."""
    if events_fd is None or not record_id:
        return
    try:
        os.write(events_fd, f"{record_id}\n".encode("ascii", "replace"))
    except (BlockingIOError, OSError):
        pass


def worker_main(settings_json: str, wake, parent_pid: int, events=None) -> None:
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the server, which stops us
    settings = Settings.model_validate_json(settings_json)
    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s worker %(process)d %(levelname)s %(message)s")
    engine = make_engine(settings.resolved_database_url)
    ctx = TaskContext(settings, make_sessionmaker(engine), ImageStore(settings.images_dir))
    kinds = available_kinds(settings)
    pid = os.getpid()
    wake_fd = wake.fileno()
    os.set_blocking(wake_fd, False)
    events_fd = None if events is None else events.fileno()
    if events_fd is not None:
        os.set_blocking(events_fd, False)
    while os.getppid() == parent_pid:
        try:
            claimed = lifecycle.claim_next(ctx.sessions, pid, list(kinds))
        except Exception:  # database unreachable or busy: wait and retry, do not crash-loop
            log.exception("claiming a job failed; retrying")
            _wait_for_wake(wake_fd, max(settings.worker_poll_s, 1.0))
            continue
        if claimed is None:
            _wait_for_wake(wake_fd, settings.worker_poll_s)
            continue
        log.info("job %s (%s) attempt %d started", claimed.id, claimed.kind, claimed.attempt)
        status = execute(ctx, claimed, kinds)
        _report_finished(events_fd, claimed.record_id)
        log.info("job %s (%s) %s", claimed.id, claimed.kind, status)
    engine.dispose()
