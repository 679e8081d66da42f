"""Operations the routers share (and the devices router calls): ingesting images,
creating measurement jobs, waiting for a job, turning records into API dicts."""

from __future__ import annotations

import asyncio
import base64
import functools
import json
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np
from fastapi import UploadFile
from starlette.concurrency import run_in_threadpool
from sqlalchemy import select
from sqlalchemy.orm import Session

from sheetgauge.api.auth import Principal
from sheetgauge.api.deps import AppState
from sheetgauge.api.errors import ApiError
from sheetgauge.core.records import resolve_thickness
from sheetgauge.gcpause import gc_paused
from sheetgauge.jobs import lifecycle
from sheetgauge.store import audit
from sheetgauge.store.handover import DecodedHandover
from sheetgauge.store.imagefile import DecodedImage, ImageError
from sheetgauge.store.models import Calibration, Job, Measurement, Part, StoredImage


# --- uploads -----------------------------------------------------------------------
async def read_upload(state: AppState, file: UploadFile | None, field: str, *, required: bool = True) -> bytes | None:
    if file is None or (isinstance(file, str) and not file):
        if required:
            raise ApiError(422, "missing_field", f"the multipart field '{field}' (a file) is required")
        return None
    if not hasattr(file, "read"):
        raise ApiError(422, "invalid_field", f"the multipart field '{field}' must be a file upload")
    limit = state.settings.max_upload_bytes
    data = await file.read(limit + 1)
    if len(data) > limit:
        raise ApiError(413, "upload_too_large", f"'{field}' exceeds the limit of {limit} bytes (SHEETGAUGE_MAX_UPLOAD_BYTES)")
    if not data:
        if required:
            raise ApiError(422, "image_unreadable", f"'{field}' is an empty file")
        return None
    return data


@dataclass(frozen=True)
class IngestedImage:
    """A validated, decoded upload; its bytes reach the store only with ``ensure_image_row``."""

    sha256: str
    decoded: DecodedImage
    data: bytes

    @property
    def size_bytes(self) -> int:
        return len(self.data)


async def ingest_image(state: AppState, data: bytes, field: str) -> IngestedImage:
    """Validate + decode off the event loop, within the decode budget (api/decoding.py):
    one decode and one hash per upload. Nothing is stored yet."""
    from sheetgauge.api.decoding import decode_upload

    try:
        decoded, sha = await decode_upload(state, data)
    except ImageError as exc:
        raise ImageError(exc.code, f"'{field}': {exc.message}", exc.status) from None
    return IngestedImage(sha, decoded, data)


def ensure_image_row(state: AppState, session: Session, img: IngestedImage) -> None:
    """Write the file (atomic, content-addressed, verified) and its row, once all checks passed."""
    state.images.put(img.data, img.decoded.header.format, sha256=img.sha256)
    if session.get(StoredImage, img.sha256) is None:
        h = img.decoded.header
        session.add(
            StoredImage(
                sha256=img.sha256,
                format=h.format,
                size_bytes=img.size_bytes,
                width=h.width,
                height=h.height,
                bit_depth=img.decoded.bit_depth,
                channels=img.decoded.channels,
            )
        )
        session.flush()


def encode_grey_png(grey: np.ndarray) -> bytes:
    """Lossless PNG of a grey frame (8 or 16 bit), e.g. a captured camera image."""
    import cv2

    if grey.ndim != 2 or grey.dtype not in (np.uint8, np.uint16):
        raise ValueError("expected a 2-D uint8 or uint16 grey image")
    ok, buf = cv2.imencode(".png", grey)
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


# --- parsing small form fields (one policy: api/textpolicy.py) --------------------------
# Thicker than any sheet a backlit station measures: a larger value is a typing error.
THICKNESS_MAX_MM = 100.0


def parse_float(value: str | None, field: str, *, minimum: float | None = None,
                maximum: float | None = None) -> float | None:
    from sheetgauge.api.textpolicy import parse_number

    return parse_number(value, field, minimum=minimum, maximum=maximum)


def clean_text(value: str | None, field: str, max_len: int = 200) -> str | None:
    from sheetgauge.api.textpolicy import clean_text as policy

    return policy(value, field, max_len)


# --- measurements ------------------------------------------------------------------------
def active_calibration(session: Session) -> Calibration | None:
    return session.scalar(
        select(Calibration)
        .where(Calibration.activated_at.is_not(None), Calibration.status == "done")
        .order_by(Calibration.activated_at.desc())
        .limit(1)
    )


def load_program(part: Part | None):
    """The part's program as the core's typed :class:`PartProgram` (None without a
    part). A part version never changes, so each (id, version) is parsed once and kept
    (a few dozen, least recently used first out). A stored program that no longer
    parses is a 409."""
    if part is None:
        return None
    return _parsed_program(part.id, part.version, json.dumps(part.program, sort_keys=True))


@functools.lru_cache(maxsize=32)
def _parsed_program(part_id: str, version: int, program_json: str):
    from sheetgauge.core.parts import PartProgram, PartProgramError

    try:
        return PartProgram.from_dict(json.loads(program_json))
    except PartProgramError as exc:
        raise ApiError(409, "invalid_part_program", f"the stored program of part {part_id} cannot be used: {exc}") from None


def resolve_references(session: Session, calibration_id: str | None, part_id: str | None):
    """The calibration and part a measurement would use, or an ApiError saying why not.

    ``calibration_id``: an id, ``None`` for the active calibration, or ``"none"`` for
    pixel mode (then the calibration is ``None``).
    """
    if calibration_id == "none":
        cal = None
    elif calibration_id is None:
        cal = active_calibration(session)
        if cal is None:
            raise ApiError(
                409,
                "no_calibration",
                "no active calibration: create one (POST /api/v1/calibrations) and activate it "
                "(POST /api/v1/calibrations/{id}/activate), or send calibration_id=none to measure in pixels",
            )
    else:
        cal = session.get(Calibration, calibration_id)
        if cal is None:
            raise ApiError(404, "calibration_not_found", f"no calibration with id {calibration_id!r}")
        if cal.status != "done":
            raise ApiError(409, "calibration_not_ready", f"calibration {cal.id} is {cal.status}, not done")
    part = None
    if part_id is not None:
        part = session.get(Part, part_id)
        if part is None or part.deleted_at is not None:
            raise ApiError(404, "part_not_found", f"no part with id {part_id!r}")
    return cal, part


def create_measurement(
    state: AppState,
    session: Session,
    principal: Principal,
    image: IngestedImage,
    *,
    calibration_id: str | None,
    thickness_mm: float | None = None,
    part_id: str | None = None,
    serial_number: str | None = None,
    station: str | None = None,
    laser_image: IngestedImage | None = None,
    laser: tuple[float, float] | None = None,
    part_temperature_c: float | None = None,
) -> Measurement:
    """Store a measurement record and its job in one transaction (committed here).

    ``calibration_id``: an id, ``None`` for the active calibration, or ``"none"`` for
    pixel mode. The thickness is resolved here, once (``core.records.resolve_thickness``:
    ``thickness_mm`` given > the part program's > ``laser`` (thickness, sigma: the laser
    or the station's displacement sensor) > none). Raises ApiError for unknown references (nothing is stored then).
    """
    cal, part = resolve_references(session, calibration_id, part_id)
    program = load_program(part)
    thickness = resolve_thickness(thickness_mm, program, laser)
    if part_temperature_c is not None:
        from sheetgauge.core.temperature import TemperatureError, temperature_correction

        try:
            temperature_correction(part_temperature_c, getattr(program, "material", None))
        except TemperatureError as exc:
            raise ApiError(422, "invalid_temperature", str(exc)) from None
    ensure_image_row(state, session, image)
    if laser_image is not None:
        ensure_image_row(state, session, laser_image)
    # the worker measures the pixels decoded here (no second read, hash and decode)
    DecodedHandover(state.settings.handover_dir).put(image.sha256, image.decoded.grey)
    h = image.decoded.header
    m = Measurement(
        image_sha256=image.sha256,
        laser_image_sha256=laser_image.sha256 if laser_image else None,
        image_width=h.width,
        image_height=h.height,
        calibration_id=cal.id if cal else None,
        units="mm" if cal else "px",
        part_id=part.id if part else None,
        part_version=part.version if part else None,
        part_program=part.program if part else None,
        thickness_mm=thickness.value_mm,
        thickness_source=thickness.source,
        thickness_u_mm=thickness.sigma_mm,
        part_temperature_c=part_temperature_c,
        serial_number=serial_number,
        station=station,
        created_by=principal.name,
        status="queued",
    )
    session.add(m)
    session.flush()
    lifecycle.submit(session, "measurement", m.id, {}, state.settings.job_max_attempts)
    audit.record(
        session,
        actor=principal.name,
        actor_role=principal.role,
        action="measurement.create",
        object_type="measurement",
        object_id=m.id,
        details={"part_id": m.part_id, "calibration_id": m.calibration_id, "serial_number": serial_number},
    )
    session.commit()
    state.notify_jobs()
    return m


def laser_thickness(state: AppState, spot: IngestedImage, backlit: IngestedImage) -> tuple[float, float]:
    """(thickness, sigma) in mm from a laser spot image with the station's active laser
    calibration (kept by the devices package); sigma is the calibration's height
    residual. Raises ApiError when there is no calibration or no spot."""
    from sheetgauge.devices.laser_calibration import LaserCalibrationStore, thickness_from_spot

    record = LaserCalibrationStore.for_station(state.settings.data_dir, state.settings.station_name).active()
    if record is None:
        raise ApiError(
            409,
            "laser_not_calibrated",
            "a laser_image was sent but the laser has no calibration: calibrate it "
            "(POST /api/v1/devices/laser/calibration), or send thickness_mm",
        )
    try:
        st = thickness_from_spot(spot.decoded.grey, backlit.decoded.grey, record)
    except ValueError as exc:
        raise ApiError(422, "laser_spot_not_found", f"laser_image: {exc}") from None
    return st.thickness_mm, laser_sigma(record)


def laser_sigma(record: dict | None) -> float:
    """The laser calibration's height residual (mm), 0 when unknown (resolve_thickness
    applies its floor)."""
    v = (record or {}).get("residual_mm")
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else 0.0


def program_gives_thickness(session: Session, part_id: str | None) -> bool:
    """Whether the part's program has a thickness, so the laser need not be read."""
    if part_id is None:
        return False
    part = session.get(Part, part_id)
    ok = part is not None and part.deleted_at is None and resolve_thickness(None, part.program).source == "part"
    session.rollback()  # end the read: no transaction stays open
    return ok


async def wait_for_record(state: AppState, model, record_id: str, timeout_s: float):
    """Wait until the record is done/failed or ``timeout_s`` passes; returns the record.

    Event-driven: the job runner wakes this waiter when a worker reports the record's job
    finished (``jobs.runner.FinishedJobs``); the record is re-read at least every
    ``RECHECK_S`` as well (a job failed by the supervisor, a lost notification).  Without
    a runner (an app that runs no jobs) it polls."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    finished = getattr(state.runner, "finished", None)
    ev = finished.register(record_id) if finished is not None else None
    delay = 0.02

    def load():
        with gc_paused(), state.sessions() as s:  # a done record's JSON: ~10^5 lists (sheetgauge.gcpause)
            return s.get(model, record_id)

    try:
        while True:
            rec = await run_in_threadpool(load)
            left = deadline - loop.time()
            if rec is None or rec.status in ("done", "failed") or left <= 0:
                return rec
            if ev is None:
                await asyncio.sleep(min(delay, left))
                delay = min(delay * 1.5, 0.25)
                continue
            try:
                await asyncio.wait_for(ev.wait(), min(RECHECK_S, left))
            except TimeoutError:
                pass
            ev.clear()
    finally:
        if ev is not None:
            finished.unregister(record_id, ev)


RECHECK_S = 1.0


def job_attempts(session: Session, record_id: str) -> int | None:
    return session.scalar(select(Job.attempts).where(Job.record_id == record_id).order_by(Job.created_at.desc()).limit(1))


def measurement_dict(m: Measurement, attempts: int | None = None) -> dict[str, Any]:
    out: dict[str, Any] = dict(m.result or {})
    out.update(
        id=m.id,
        status=m.status,
        created_at=m.created_at,
        finished_at=m.finished_at,
        created_by=m.created_by,
        units=m.units,
        calibration_id=m.calibration_id,
        part_id=m.part_id,
        part_version=m.part_version,
        thickness_mm=m.thickness_mm,
        thickness_source=m.thickness_source,
        thickness_u_mm=m.thickness_u_mm,
        image_size=[m.image_width, m.image_height],
        image_sha256=m.image_sha256,
        serial_number=m.serial_number,
        station=m.station,
        verdict=m.verdict,
        error=m.error,
        error_code=m.error_code,
        review=m.review,
        attempts=attempts,
    )
    out.setdefault("operator", m.created_by)  # who measured: the person's name or the key's name
    return out


def calibration_dict(c: Calibration, active_id: str | None, attempts: int | None = None) -> dict[str, Any]:
    out: dict[str, Any] = dict(c.result or {})
    out.update(
        id=c.id,
        status=c.status,
        created_at=c.created_at,
        finished_at=c.finished_at,
        created_by=c.created_by,
        active=c.id == active_id,
        activated_at=c.activated_at,
        target=c.target,
        images=c.images,
        plane_image=c.plane_image,
        error=c.error,
        error_code=c.error_code,
        attempts=attempts,
    )
    return out


# --- cursors -------------------------------------------------------------------------------
def encode_cursor(created_at: datetime, record_id: str | int) -> str:
    raw = json.dumps([created_at.isoformat(), record_id]).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def decode_cursor(cursor: str) -> tuple[datetime, Any]:
    try:
        raw = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4))
        at, rid = json.loads(raw)
        parsed = datetime.fromisoformat(at)
        if parsed.tzinfo is None:
            raise ValueError
        parsed = parsed.astimezone(UTC)  # OverflowError: a date with no UTC time
        if isinstance(rid, bool) or not isinstance(rid, (str, int)) or (isinstance(rid, int) and not 0 <= rid < 2**63):
            raise ValueError
        return parsed, rid
    except Exception:
        raise ApiError(422, "invalid_cursor", "the cursor is not one this server gave out") from None
