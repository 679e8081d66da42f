"""How a task's outcome becomes the job's state (worker.execute), without processes."""

from __future__ import annotations

import pytest

from sheetgauge.core.parts import PartProgramError
from sheetgauge.core.pipeline import MeasurementError
from sheetgauge.jobs import lifecycle
from sheetgauge.jobs.tasks import TaskContext, TaskError, jsonable
from sheetgauge.jobs.worker import execute
from sheetgauge.settings import Settings
from sheetgauge.store.db import make_engine, make_sessionmaker, session_scope
from sheetgauge.store.imagestore import ImageStore
from sheetgauge.store.migrate import upgrade
from sheetgauge.store.models import Calibration, Job


@pytest.fixture
def ctx(db_url, tmp_path):
    engine = make_engine(db_url)
    upgrade(engine)
    yield TaskContext(Settings(data_dir=tmp_path), make_sessionmaker(engine), ImageStore(tmp_path / "images"))
    engine.dispose()


def raising(exc):
    def task(_ctx, _rid, _params):
        raise exc

    return task


CASES = [
    (lambda c, r, p: {"ok": 1}, "done", None),
    (raising(TaskError("calibration_not_ready", "not done")), "failed", "calibration_not_ready"),
    (raising(MeasurementError("no part in the image")), "failed", "invalid_input"),
    (raising(PartProgramError("holes[0].diameter must be positive")), "failed", "invalid_part_program"),
    # a ValueError that is not the core's "cannot be measured" is a bug, not bad input
    (raising(ValueError("operands could not be broadcast together")), "failed", "internal_error"),
    (raising(ModuleNotFoundError("No module named 'scipy'")), "failed", "internal_error"),
    (raising(ZeroDivisionError("bug")), "failed", "internal_error"),
    (lambda c, r, p: {"x": object()}, "failed", "internal_error"),  # a result that cannot be stored
]


@pytest.mark.parametrize("task,status,code", CASES)
def test_outcomes_map_to_status_and_stable_codes(ctx, task, status, code):
    with session_scope(ctx.sessions) as s:
        s.add(Calibration(id="c1", target={}, images=[], plane_image={}))
        s.flush()
        lifecycle.submit(s, "calibration", "c1", {}, 3)
    claimed = lifecycle.claim_next(ctx.sessions, 1, ["calibration"])
    assert execute(ctx, claimed, {"calibration": task}) == status
    with ctx.sessions() as s:
        job, cal = s.get(Job, claimed.id), s.get(Calibration, "c1")
        assert job.status == cal.status == status and job.error_code == cal.error_code == code
        assert job.finished_at is not None and (job.error is None) == (status == "done")
        assert cal.result == ({"ok": 1} if status == "done" else None)


def test_unknown_kinds_fail_cleanly(ctx):
    with session_scope(ctx.sessions) as s:
        lifecycle.submit(s, "mystery", None, {}, 3)
    claimed = lifecycle.claim_next(ctx.sessions, 1, ["mystery"])
    assert execute(ctx, claimed, {}) == "failed"
    with ctx.sessions() as s:
        assert s.get(Job, claimed.id).error_code == "unknown_job_kind"


def test_jsonable_makes_numpy_and_non_finite_values_json_safe():
    import numpy as np

    out = jsonable({"a": np.float32(1.5), "b": np.arange(3), "c": (np.int64(2), float("nan")), "d": np.bool_(True),
                    "e": {1: np.inf}})
    assert out == {"a": 1.5, "b": [0, 1, 2], "c": [2, None], "d": True, "e": {"1": None}}
    assert type(out["a"]) is float and type(out["b"][0]) is int


def test_jsonable_keeps_point_rows_of_finite_floats_and_cleans_the_others():
    rows = [[1.5, 2.0], [3.25, -4.0]]
    out = jsonable({"upper": rows, "bad": [[1.0, float("nan")], [float("inf"), 2.0]], "mixed": [[1.0, 2], [3.0, "x"]],
                    "tup": ([0.5, 1.5],), "ragged": [[1.0], [2.0, 3.0, float("-inf")]], "nested": [[[1.0]], [2.0]]})
    assert out["upper"] == rows
    assert out["bad"] == [[1.0, None], [None, 2.0]]
    assert out["mixed"] == [[1.0, 2], [3.0, "x"]] and type(out["mixed"][0][1]) is int
    assert out["tup"] == [[0.5, 1.5]] and type(out["tup"]) is list
    assert out["ragged"] == [[1.0], [2.0, 3.0, None]]
    assert out["nested"] == [[[1.0]], [2.0]]
