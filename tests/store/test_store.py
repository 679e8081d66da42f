"""Storage on SQLite and PostgreSQL: migrations, records, keys, the durable job queue."""

from __future__ import annotations

import hashlib
import threading
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import func, inspect, select

from sheetgauge.jobs import lifecycle
from sheetgauge.store import audit
from sheetgauge.store.db import make_engine, make_sessionmaker, session_scope
from sheetgauge.store.keys import create_key, find_key, hash_key, rotate_bootstrap_key
from sheetgauge.store.migrate import current_revision, head_revision, upgrade
from sheetgauge.store.models import ApiKey, AuditEntry, Calibration, Job, Measurement, StoredImage


@pytest.fixture
def sessions(db_url):
    engine = make_engine(db_url)
    upgrade(engine)
    yield make_sessionmaker(engine)
    engine.dispose()


def test_migrations_create_every_table_and_are_idempotent(db_url):
    engine = make_engine(db_url)
    assert current_revision(engine) is None
    upgrade(engine)
    upgrade(engine)  # a second run is a no-op
    assert current_revision(engine) == head_revision()
    tables = set(inspect(engine).get_table_names())
    assert {"api_keys", "images", "calibrations", "parts", "measurements", "jobs", "audit_log"} <= tables
    engine.dispose()


def test_sqlite_uses_wal(tmp_path):
    engine = make_engine(f"sqlite:///{tmp_path / 'w.db'}")
    with engine.connect() as c:
        assert c.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert c.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    engine.dispose()


def _image(s, sha="a" * 64):
    s.add(StoredImage(sha256=sha, format="png", size_bytes=10, width=4, height=3, bit_depth=8, channels=1))
    s.flush()
    return sha


def test_records_round_trip_with_utc_times_and_json(sessions):
    t = datetime(2026, 3, 1, 12, 30, 15, 123456, tzinfo=UTC)
    with session_scope(sessions) as s:
        sha = _image(s)
        s.add(
            Measurement(
                id="m1", image_sha256=sha, image_width=4, image_height=3, units="px", created_at=t,
                result={"dimensions": [{"name": "d", "value": 1.25, "pass": None}], "nested": {"a": [1, 2]}},
            )
        )
    with sessions() as s:
        m = s.get(Measurement, "m1")
        assert m.created_at == t and m.created_at.tzinfo is not None
        assert m.result["dimensions"][0]["value"] == 1.25 and m.result["nested"] == {"a": [1, 2]}
        assert m.status == "queued" and m.thickness_source == "none"


def test_non_utc_times_are_stored_as_the_same_instant(sessions):
    from datetime import timezone

    t = datetime(2026, 3, 1, 14, 0, tzinfo=timezone(timedelta(hours=2)))
    with session_scope(sessions) as s:
        s.add(AuditEntry(at=t, actor="x", action="a", object_type="o"))
    with sessions() as s:
        e = s.scalar(select(AuditEntry))
        assert e.at == t and e.at.utcoffset() == timedelta(0) and e.at.hour == 12


def test_foreign_keys_are_enforced(sessions):
    from sqlalchemy.exc import IntegrityError

    with pytest.raises(IntegrityError):
        with session_scope(sessions) as s:
            s.add(Measurement(image_sha256="f" * 64, image_width=1, image_height=1, units="px"))


def test_keys_are_stored_hashed_and_revocable(sessions):
    with session_scope(sessions) as s:
        new = create_key(s, "line 3", "operator")
        key = new.key
    assert key.startswith("sg_") and len(key) >= 40
    with sessions() as s:
        row = s.scalar(select(ApiKey))
        assert row.key_hash == hashlib.sha256(key.encode()).hexdigest() == hash_key(key)
        assert key not in (row.key_hash, row.prefix, row.name)
        assert find_key(s, key).role == "operator"
        assert find_key(s, key + "x") is None
    with pytest.raises(ValueError):
        with session_scope(sessions) as s:
            create_key(s, "bad", "superuser")


def test_bootstrap_key_rotation_revokes_only_the_previous_bootstrap_key(sessions):
    with session_scope(sessions) as s:
        first = rotate_bootstrap_key(s).key
        lasting = create_key(s, "mes", "mes").key
    with session_scope(sessions) as s:
        second = rotate_bootstrap_key(s).key
    with sessions() as s:
        assert find_key(s, first) is None
        assert find_key(s, second).role == "admin"
        assert find_key(s, lasting).role == "mes"


def _queue(sessions, n, kind="_sleep", max_attempts=3):
    ids = []
    with session_scope(sessions) as s:
        for i in range(n):
            job = lifecycle.submit(s, kind, None, {"i": i}, max_attempts)
            s.flush()
            ids.append(job.id)
    return ids


def test_concurrent_claims_take_each_job_exactly_once(sessions):
    ids = _queue(sessions, 30)
    claimed: list[str] = []
    lock = threading.Lock()

    def worker(pid):
        while True:
            c = lifecycle.claim_next(sessions, pid, ["_sleep"])
            if c is None:
                return
            with lock:
                claimed.append(c.id)

    threads = [threading.Thread(target=worker, args=(1000 + i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(claimed) == sorted(ids)
    with sessions() as s:
        assert s.scalar(select(func.count()).select_from(Job).where(Job.status == "running")) == 30


def test_claim_order_is_oldest_first_and_filters_kinds(sessions):
    a = _queue(sessions, 1, kind="measurement")[0]
    b = _queue(sessions, 1, kind="_sleep")[0]
    assert lifecycle.claim_next(sessions, 1, ["_sleep"]).id == b
    assert lifecycle.claim_next(sessions, 1, ["_sleep"]) is None
    assert lifecycle.claim_next(sessions, 1, ["measurement", "_sleep"]).id == a


def test_a_lost_claim_cannot_overwrite_the_newer_outcome(sessions):
    _queue(sessions, 1)
    first = lifecycle.claim_next(sessions, 11, ["_sleep"])
    lifecycle.requeue_jobs_of_worker(sessions, 11, "worker died")
    second = lifecycle.claim_next(sessions, 12, ["_sleep"])
    assert second.id == first.id and second.attempt == 2 and second.token != first.token
    assert lifecycle.finish_done(sessions, first, {"stale": True}) is False
    assert lifecycle.finish_done(sessions, second, {"fresh": True}) is True
    assert lifecycle.finish_failed(sessions, first, "x", "late") is False
    with sessions() as s:
        job = s.get(Job, first.id)
        assert job.status == "done" and job.attempts == 2


def test_interrupted_jobs_are_requeued_then_failed_when_out_of_attempts(sessions):
    with session_scope(sessions) as s:
        sha = _image(s)
        m = Measurement(id="m2", image_sha256=sha, image_width=4, image_height=3, units="px")
        s.add(m)
        s.flush()
        lifecycle.submit(s, "measurement", "m2", {}, 2)
    for attempt in (1, 2):
        c = lifecycle.claim_next(sessions, 7, ["measurement"])
        assert c.attempt == attempt
        with sessions() as s:
            assert s.get(Measurement, "m2").status == "running"
        (outcome,) = lifecycle.recover_interrupted(sessions)
        assert outcome[1] == ("queued" if attempt == 1 else "failed")
    with sessions() as s:
        m = s.get(Measurement, "m2")
        assert m.status == "failed" and m.error_code == "job_interrupted"
        assert "server stopped" in m.error and "2 attempt" in m.error


def test_graceful_stop_refunds_the_attempt(sessions):
    _queue(sessions, 1, max_attempts=1)
    c = lifecycle.claim_next(sessions, 5, ["_sleep"])
    assert lifecycle.requeue_jobs_of_worker(sessions, 5, "server stopped", refund=True) == [(c.id, "queued")]
    with sessions() as s:
        assert s.get(Job, c.id).attempts == 0


def test_timeouts_fail_only_old_jobs_of_the_given_workers(sessions):
    ids = _queue(sessions, 2)
    a = lifecycle.claim_next(sessions, 21, ["_sleep"])
    b = lifecycle.claim_next(sessions, 22, ["_sleep"])
    with session_scope(sessions) as s:
        s.get(Job, a.id).started_at = datetime.now(UTC) - timedelta(seconds=100)
        s.get(Job, b.id).started_at = datetime.now(UTC) - timedelta(seconds=100)
    assert lifecycle.fail_timed_out(sessions, {21}, 50) == [(a.id, 21)]
    with sessions() as s:
        assert s.get(Job, a.id).error_code == "timeout"
        assert s.get(Job, b.id).status == "running"
    assert sorted(ids) == sorted([a.id, b.id])


def test_finishing_mirrors_status_and_result_into_the_record(sessions):
    with session_scope(sessions) as s:
        s.add(Calibration(id="c1", target={"type": "circle_grid"}, images=[], plane_image={}))
        s.flush()
        lifecycle.submit(s, "calibration", "c1", {}, 3)
    c = lifecycle.claim_next(sessions, 3, ["calibration"])
    assert lifecycle.finish_done(sessions, c, {"rms_reprojection_px": 0.1})
    with sessions() as s:
        cal = s.get(Calibration, "c1")
        assert cal.status == "done" and cal.result == {"rms_reprojection_px": 0.1} and cal.finished_at


def test_audit_entries_commit_with_their_change(sessions):
    with pytest.raises(RuntimeError):
        with session_scope(sessions) as s:
            audit.record(s, actor="a", actor_role="admin", action="part.delete", object_type="part", object_id="p")
            raise RuntimeError("change failed")
    with sessions() as s:
        assert s.scalar(select(func.count()).select_from(AuditEntry)) == 0
