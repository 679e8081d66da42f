"""Jobs survive killed workers and killed servers; timeouts and bad input fail cleanly.

These run the real server (``python -m sheetgauge run``) in a subprocess with worker
processes, and use the internal ``_sleep`` job kind (enabled by
SHEETGAUGE_ENABLE_TEST_JOBS) so the machinery is tested apart from metrology results.
"""

from __future__ import annotations

import os
import signal
import time

import pytest
from sqlalchemy import select

from service_helpers import png, wait_status
from sheetgauge.jobs import lifecycle
from sheetgauge.store.db import make_engine, make_sessionmaker, session_scope
from sheetgauge.store.models import Job, Measurement


class Db:
    def __init__(self, url: str):
        self.engine = make_engine(url)
        self.sessions = make_sessionmaker(self.engine)

    def submit_sleep(self, seconds: float, marker=None, fail=None, max_attempts=3) -> str:
        params = {"seconds": seconds, "marker": str(marker) if marker else None, "fail": fail}
        with session_scope(self.sessions) as s:
            job = lifecycle.submit(s, "_sleep", None, params, max_attempts)
            s.flush()
            return job.id

    def job(self, job_id: str) -> Job:
        with self.sessions() as s:
            return s.get(Job, job_id)

    def wait(self, job_id: str, statuses, timeout_s: float = 60) -> Job:
        deadline = time.monotonic() + timeout_s
        while True:
            job = self.job(job_id)
            if job.status in statuses:
                return job
            if time.monotonic() > deadline:
                raise AssertionError(f"job {job_id} still {job.status} after {timeout_s} s")
            time.sleep(0.05)


@pytest.fixture
def db_of():
    dbs = []

    def make(server):
        db = Db(server.database_url)
        dbs.append(db)
        return db

    yield make
    for db in dbs:
        db.engine.dispose()


def starts(marker) -> list[int]:
    return [int(x) for x in marker.read_text().split()] if marker.exists() else []


def wait_started(marker, n: int = 1, timeout_s: float = 60) -> None:
    """Until the task itself has begun (the job is 'running' from its claim, a moment before)."""
    deadline = time.monotonic() + timeout_s
    while len(starts(marker)) < n:
        if time.monotonic() > deadline:
            raise AssertionError(f"the task did not start {n} time(s) within {timeout_s} s")
        time.sleep(0.02)


def test_a_killed_worker_process_does_not_lose_its_job(live_server_factory, db_of, tmp_path, server_db_env):
    server = live_server_factory(SHEETGAUGE_WORKERS=1, **server_db_env)
    db = db_of(server)
    marker = tmp_path / "starts"
    job_id = db.submit_sleep(2.0, marker)
    running = db.wait(job_id, ("running",))
    wait_started(marker)
    pid = running.worker_pid
    assert pid and pid != server.proc.pid
    os.kill(pid, signal.SIGKILL)
    done = db.wait(job_id, ("done",))
    assert done.attempts == 2 and done.error is None
    first, second = starts(marker)
    assert first == pid and second != pid  # re-run by the replacement worker
    assert server.proc.poll() is None  # the server itself carried on
    # ...and the replacement worker takes new jobs
    assert db.wait(db.submit_sleep(0.0), ("done",)).attempts == 1


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def server_db_env(request) -> dict:
    """Server settings for a database on each backend (the server's own SQLite file, or
    a fresh PostgreSQL database)."""
    if request.param == "sqlite":
        return {}
    return {"SHEETGAUGE_DATABASE_URL": request.getfixturevalue("pg_server").create_database()}


def test_a_killed_server_requeues_its_running_job_on_restart(live_server_factory, db_of, tmp_path, server_db_env):
    server = live_server_factory(SHEETGAUGE_WORKERS=1, **server_db_env)
    db = db_of(server)
    marker = tmp_path / "starts"
    job_id = db.submit_sleep(3.0, marker)
    db.wait(job_id, ("running",))
    wait_started(marker)
    server.kill()  # SIGKILL to the server and its workers: a crash / power cut
    time.sleep(0.3)
    assert db.job(job_id).status == "running"  # nobody was left to record anything
    assert len(starts(marker)) == 1
    live_server_factory(SHEETGAUGE_WORKERS=1, **server_db_env)
    done = db.wait(job_id, ("done",))
    assert done.attempts == 2 and len(starts(marker)) == 2


def test_orphaned_workers_die_with_their_server(live_server_factory, db_of, tmp_path):
    server = live_server_factory(SHEETGAUGE_WORKERS=1)
    db = db_of(server)
    job_id = db.submit_sleep(30.0, tmp_path / "m")
    pid = db.wait(job_id, ("running",)).worker_pid
    os.kill(server.proc.pid, signal.SIGKILL)  # only the server, not its process group
    server.proc.wait(10)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail("the worker outlived its server")


def test_a_job_interrupted_too_often_fails_with_the_reason(live_server_factory, db_of, tmp_path):
    env = dict(SHEETGAUGE_WORKERS=1, SHEETGAUGE_JOB_MAX_ATTEMPTS=1)
    server = live_server_factory(**env)
    db = db_of(server)
    job_id = db.submit_sleep(5.0, tmp_path / "m", max_attempts=1)
    db.wait(job_id, ("running",))
    server.kill()
    live_server_factory(**env)
    failed = db.wait(job_id, ("failed",))
    assert failed.error_code == "job_interrupted"
    assert "server stopped" in failed.error and "1 attempt" in failed.error


def test_a_graceful_stop_requeues_without_spending_an_attempt(live_server_factory, db_of, tmp_path):
    env = dict(SHEETGAUGE_WORKERS=1, SHEETGAUGE_JOB_MAX_ATTEMPTS=1)
    server = live_server_factory(**env)
    db = db_of(server)
    job_id = db.submit_sleep(3.0, tmp_path / "m", max_attempts=1)
    db.wait(job_id, ("running",))
    server.stop()  # SIGTERM: uvicorn shuts down, the runner stops its workers
    # (uvicorn re-raises the signal after its graceful shutdown, hence -15 and not 0)
    assert server.proc.returncode in (0, -signal.SIGTERM), server.log()[-2000:]
    job = db.job(job_id)
    assert job.status == "queued" and job.attempts == 0
    live_server_factory(**env)
    assert db.wait(job_id, ("done",)).attempts == 1


def test_timeouts_kill_the_job_and_the_pool_carries_on(live_server_factory, db_of, tmp_path):
    server = live_server_factory(SHEETGAUGE_WORKERS=1, SHEETGAUGE_JOB_TIMEOUT_S=1)
    db = db_of(server)
    job_id = db.submit_sleep(60.0, tmp_path / "m")
    pid = db.wait(job_id, ("running",)).worker_pid
    failed = db.wait(job_id, ("failed",), timeout_s=30)
    assert failed.error_code == "timeout" and "SHEETGAUGE_JOB_TIMEOUT_S" in failed.error
    nxt = db.wait(db.submit_sleep(0.0), ("done",), timeout_s=60)
    assert nxt.worker_pid != pid


def test_value_errors_from_a_task_fail_the_job_as_invalid_input(live_server_factory, db_of):
    server = live_server_factory(SHEETGAUGE_WORKERS=1)
    db = db_of(server)
    failed = db.wait(db.submit_sleep(0.0, fail="the image shows no part"), ("failed",))
    assert failed.error_code == "invalid_input" and failed.error == "the image shows no part"
    assert failed.attempts == 1  # bad input is not retried


def test_measurements_accepted_before_a_crash_are_processed_after_restart(live_server_factory, db_of, tmp_path):
    server = live_server_factory(SHEETGAUGE_WORKERS=1)
    db = db_of(server)
    blocker = db.submit_sleep(3.0, tmp_path / "m")  # keeps the only worker busy
    db.wait(blocker, ("running",))
    with server.client() as c:
        ids = []
        for i in range(3):
            r = c.post(
                "/api/v1/measurements",
                data={"calibration_id": "none", "serial_number": f"SN{i}"},
                files={"image": (f"p{i}.png", png(seed=i), "image/png")},
            )
            assert r.status_code == 202, r.text
            assert r.json()["status"] == "queued"
            ids.append(r.json()["id"])
    server.kill()
    server2 = live_server_factory(SHEETGAUGE_WORKERS=1)
    with server2.client() as c:
        for mid in ids:
            rec = wait_status(c, f"/api/v1/measurements/{mid}", timeout_s=120)
            # processed by the pipeline (done, or failed with the pipeline's reason), not lost
            assert rec["error_code"] != "job_interrupted", rec
            if rec["status"] == "failed":
                assert rec["error"]
    with db.sessions() as s:
        assert {m.id for m in s.scalars(select(Measurement))} == set(ids)
