"""What each job kind does. A task reads its inputs (record + image files), calls the
metrology core, and returns a JSON-ready result; it never writes job state itself.

Core modules are imported inside the task, so that the server process, which never
runs a task, does not load them.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from itertools import chain
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from sheetgauge.settings import Settings
from sheetgauge.store.handover import DecodedHandover
from sheetgauge.store.imagefile import decode
from sheetgauge.store.imagestore import ImageStore
from sheetgauge.store.models import Calibration, Measurement, StoredImage


class TaskError(Exception):
    """A clean, expected failure with a stable code (shown as the record's ``error``)."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


@dataclass
class TaskContext:
    settings: Settings
    sessions: sessionmaker[Session]
    images: ImageStore

    def load_grey(self, sha256: str) -> np.ndarray:
        """The grey pixels of a stored image: the server's decoded copy when it left one
        (``store.handover``: no second read, hash and decode), else the stored file."""
        with self.sessions() as s:
            meta = s.get(StoredImage, sha256)
            if meta is None:
                raise TaskError("image_missing", f"image {sha256} is not in the store")
            fmt, shape = meta.format, (meta.height, meta.width)
        grey = DecodedHandover(self.settings.handover_dir).take(sha256, shape)
        if grey is not None:
            return grey
        try:
            data = self.images.get(sha256, fmt)
        except OSError as exc:
            raise TaskError("image_missing", f"image {sha256} cannot be read from the store: {exc}") from exc
        return decode(data, self.settings.max_pixels).grey


def _float(v: float):
    return v if math.isfinite(v) else None


def _floats(values: list) -> list:
    return [v if math.isfinite(v) else None for v in values]


def jsonable(value: Any) -> Any:
    """Numpy scalars/arrays -> Python; NaN/inf -> None (JSON has no such numbers).

    Dispatched on the exact type (a record holds ~10^5 numbers: point lists of every
    contour), with lists of plain floats converted in one comprehension and lists of
    rows of finite floats (the contours' points) checked in C-level passes and kept as
    they are; subclasses and numpy types take the general path."""
    t = type(value)
    if t is float:
        return value if math.isfinite(value) else None
    if t is str or t is int or t is bool or value is None:
        return value
    if t is dict:
        return {k if type(k) is str else str(k): jsonable(v) for k, v in value.items()}
    if t is list or t is tuple:
        if value:
            t0 = type(value[0])
            if t0 is float and all(type(v) is float for v in value):
                return _floats(value)
            if t0 is list and _finite_float_rows(value):
                return value if t is list else list(value)
        return [jsonable(v) for v in value]
    return _jsonable_other(value)


def _finite_float_rows(value: list) -> bool:
    """Whether ``value`` is a list of lists of finite plain floats (JSON as it is)."""
    if set(map(type, value)) != {list}:
        return False
    items = set(map(type, chain.from_iterable(value)))
    return items == {float} and all(map(math.isfinite, chain.from_iterable(value)))


def _jsonable_other(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _float(float(value))
    return value


def run_measurement(ctx: TaskContext, record_id: str, params: dict) -> dict:
    """Measure the record's image with its calibration (camera, plane and the
    covariance's uncertainty model together, ``core.records.CalibrationRecord``), its
    part program (parsed once, here) and the thickness the service resolved when it
    stored the record (value, source and standard uncertainty)."""
    from sheetgauge.core.parts import PartProgram
    from sheetgauge.core.pipeline import MeasureOptions, measure_part
    from sheetgauge.core.records import CalibrationRecord, ThicknessSpec
    from sheetgauge.core.temperature import temperature_correction

    with ctx.sessions() as s:
        m = s.get(Measurement, record_id)
        if m is None:
            raise TaskError("record_missing", f"measurement {record_id} no longer exists")
        cal = s.get(Calibration, m.calibration_id) if m.calibration_id else None
        if cal is not None and cal.status != "done":
            raise TaskError("calibration_not_ready", f"calibration {cal.id} is not done")
        cal_rec = {**(cal.result or {}), "id": cal.id} if cal is not None else None
        image_sha = m.image_sha256
        program = m.part_program
        thickness = ThicknessSpec(m.thickness_mm, m.thickness_source or "none", m.thickness_u_mm or 0.0)
        temperature_c = m.part_temperature_c
    image = ctx.load_grey(image_sha)

    camera = plane = None
    options = MeasureOptions()
    unknown_cal_u = None
    if cal_rec is not None:
        crec = CalibrationRecord.from_dict(cal_rec)
        camera, plane, model = crec.model(thickness.sigma_mm)
        options = MeasureOptions(uncertainty=model)
        unknown_cal_u = crec.unknown_uncertainty()
    part = PartProgram.from_dict(program) if program is not None else None
    thermal = None
    if temperature_c is not None and camera is not None:
        thermal = temperature_correction(temperature_c, getattr(part, "material", None))
        options = MeasureOptions(uncertainty=dataclasses.replace(
            options.uncertainty, scale_factor=thermal.factor, scale_factor_rel_u=thermal.rel_u))
    result = measure_part(image, camera=camera, plane=plane, thickness_mm=thickness.value_mm, part=part,
                          options=options, thickness_source=thickness.source)
    out = jsonable(result.to_dict())  # the collector is paused for the whole job (jobs.worker.execute)
    if unknown_cal_u is not None:
        # say so in the record: the calibration's share of every u is a stated default
        note = (f"calibration uncertainty not known ({unknown_cal_u['reason']}); a stated default is used: "
                f"relative scale {100 * unknown_cal_u['scale_rel_u']:.3g} %, registration {unknown_cal_u['position_u_px']:.3g} px")
        out["warnings"] = [*(out.get("warnings") or []), note]
        if out.get("verdict") not in (None, "pass"):
            out["verdict_reasons"] = [*(out.get("verdict_reasons") or []), note]
    out["thickness_u_mm"] = thickness.sigma_mm
    out["temperature"] = None if thermal is None else thermal.to_dict()
    return out


def run_calibration(ctx: TaskContext, record_id: str, params: dict) -> dict:
    with ctx.sessions() as s:
        cal = s.get(Calibration, record_id)
        if cal is None:
            raise TaskError("record_missing", f"calibration {record_id} no longer exists")
        target, images, plane_ref = cal.target, list(cal.images), dict(cal.plane_image)
    loaded = [(item["name"], ctx.load_grey(item["sha256"])) for item in images]
    plane_image = ctx.load_grey(plane_ref["sha256"])

    from sheetgauge.core.calibration import calibrate

    result = calibrate(loaded, target, plane_image)
    return jsonable(result.to_dict())


def run_sleep(ctx: TaskContext, record_id: str | None, params: dict) -> dict:
    """Internal test kind: records each start in a marker file, then sleeps."""
    marker = params.get("marker")
    if marker:
        with open(marker, "a") as f:
            f.write(f"{os.getpid()}\n")
    time.sleep(float(params.get("seconds", 0.0)))
    if params.get("fail"):  # as the core says "this input cannot be measured"
        from sheetgauge.core.pipeline import MeasurementError

        raise MeasurementError(str(params["fail"]))
    return {"slept_s": float(params.get("seconds", 0.0))}


TASKS: dict[str, Callable[[TaskContext, str | None, dict], dict]] = {
    "measurement": run_measurement,
    "calibration": run_calibration,
}


def available_kinds(settings: Settings) -> dict[str, Callable]:
    kinds = dict(TASKS)
    if settings.enable_test_jobs:
        kinds["_sleep"] = run_sleep
    return kinds
