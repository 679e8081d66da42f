"""Measurements: POST an image -> a job; read, list, export, trend, review."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from fastapi import Depends, File, Form, Path, Query, UploadFile
from fastapi.responses import Response
from sqlalchemy import and_, or_, select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from sheetgauge.api.auth import Principal, require_roles
from sheetgauge.api.deps import DbSession, State
from sheetgauge.api.errors import ApiError, error_response
from sheetgauge.api.routers._common import make_router
from sheetgauge.api.routers.quality import select_series
from sheetgauge.api.schemas import Measurement as MeasurementSchema
from sheetgauge.api.textpolicy import NAME_SCHEMA
from sheetgauge.gcpause import gc_paused
from sheetgauge.api.schemas import TOLERANCE_CONVENTION, MeasurementPage, ReviewIn, Trend
from sheetgauge.api.services import (
    THICKNESS_MAX_MM,
    clean_text,
    create_measurement,
    decode_cursor,
    encode_cursor,
    ingest_image,
    job_attempts,
    laser_thickness,
    measurement_dict,
    parse_float,
    program_gives_thickness,
    read_upload,
    wait_for_record,
)
from sheetgauge.store import audit, reviews
from sheetgauge.store.imagefile import decode, to_display_png
from sheetgauge.store.models import Measurement, StoredImage, utcnow
from sheetgauge.webhooks.outbox import emit, measurement_data

router = make_router("measurements")
AnyRole = Annotated[Principal, Depends(require_roles("operator", "qa", "mes", "admin"))]
Measurer = Annotated[Principal, Depends(require_roles("operator", "mes", "admin"))]
Reviewer = Annotated[Principal, Depends(require_roles("qa", "admin"))]
IdPath = Annotated[str, Path(max_length=64)]

# Failures of a job that finished while the POST waited, answered as 4xx (bad input).
INPUT_ERROR_CODES = {"invalid_input", "image_unreadable", "image_too_large", "image_depth_unsupported"}


def respond_job(state, model, rec, to_dict, session_factory, schema, *, waited: bool = True) -> Response:
    """201 with the finished record, 202 while it is queued/running, 422 for bad input.
    The body goes through ``schema`` so it reads exactly like the record's GET.

    ``waited=True``: ``rec`` is the record as ``wait_for_record`` last read it (done,
    failed, or as the wait ended), not read again (a record of a few MB costs its JSON
    parse each time); only the job's attempts are looked up.
    ``waited=False`` (``sync_wait_s`` = 0: the POST does not wait for the job): always
    202 with ``rec`` as it was stored (queued, 0 attempts), never a re-read, so the
    answer does not depend on how far a worker got in the meantime.
    The body is serialised by the schema itself (:func:`schema_response`)."""
    if waited:
        with session_factory() as s:  # closed before to_dict: no nested SQLite transactions
            attempts = job_attempts(s, rec.id)
    else:
        attempts = 0
    body = to_dict(rec, attempts)
    if rec.status == "failed" and rec.error_code in INPUT_ERROR_CODES:
        return error_response(422, rec.error_code, f"{rec.error} ({model.__tablename__[:-1]} {rec.id} recorded as failed)")
    status = 201 if rec.status in ("done", "failed") else 202
    return schema_response(schema, body, status, {"Location": f"/api/v1/{model.__tablename__}/{rec.id}"})


def schema_response(schema, body: dict, status: int = 200, headers: dict | None = None) -> Response:
    """``body`` validated by ``schema`` and serialised by it (pydantic-core's JSON: the
    same document as a route's ``response_model`` gives, in a fraction of the time for a
    record of ~10^5 numbers)."""
    with gc_paused():  # a record's ~10^5 lists validated into models (sheetgauge.gcpause)
        data = schema.model_validate(body).model_dump_json(by_alias=True)
    return Response(data, status_code=status, media_type="application/json", headers=headers)


@router.post(
    "/measurements",
    status_code=202,
    response_model=MeasurementSchema,
    responses={201: {"model": MeasurementSchema, "description": "Finished while the request waited"}},
    summary="Measure a part (a job; poll the record until done or failed)",
)
async def post_measurement(
    state: State,
    session: DbSession,
    principal: Measurer,
    image: Annotated[UploadFile, File(description="the backlit image of the part")],
    calibration_id: Annotated[str | None, Form(max_length=64, description="an id, absent for the active one, or 'none' for pixels")] = None,
    thickness_mm: Annotated[str | None, Form(max_length=64)] = None,
    part_id: Annotated[str | None, Form(max_length=64)] = None,
    serial_number: Annotated[str | None, Form(max_length=200, json_schema_extra=NAME_SCHEMA)] = None,
    station: Annotated[str | None, Form(max_length=200, json_schema_extra=NAME_SCHEMA)] = None,
    laser_image: Annotated[UploadFile | str | None, File(description="optional laser spot image")] = None,
    part_temperature_c: Annotated[str | None, Form(max_length=64, description=(
        "the part's temperature (°C): lengths are referred to 20 °C with the program's material "
        "(docs/conventions.md)"))] = None,
) -> Response:
    thickness = parse_float(thickness_mm, "thickness_mm", minimum=0.0, maximum=THICKNESS_MAX_MM)
    temperature = parse_float(part_temperature_c, "part_temperature_c", minimum=-273.15, maximum=1000.0)
    serial = clean_text(serial_number, "serial_number")
    station_ = clean_text(station, "station")
    data = await read_upload(state, image, "image")
    img = await ingest_image(state, data, "image")
    laser = None
    laser_reading = None
    if hasattr(laser_image, "read"):
        laser_data = await read_upload(state, laser_image, "laser_image", required=False)
        if laser_data is not None:
            laser = await ingest_image(state, laser_data, "laser_image")
    # the laser is read only when neither the request nor the program gives a thickness
    if laser is not None and thickness is None and not await run_in_threadpool(program_gives_thickness, session, part_id or None):
        laser_reading = await run_in_threadpool(laser_thickness, state, laser, img)
    m = await run_in_threadpool(
        create_measurement,
        state,
        session,
        principal,
        img,
        calibration_id=(calibration_id or None),
        thickness_mm=thickness,
        part_id=part_id or None,
        serial_number=serial,
        station=station_,
        laser_image=laser,
        laser=laser_reading,
        part_temperature_c=temperature,
    )
    await run_in_threadpool(session.close)
    waited = state.settings.sync_wait_s > 0
    rec = await wait_for_record(state, Measurement, m.id, state.settings.sync_wait_s) if waited else m
    return await run_in_threadpool(
        respond_job, state, Measurement, rec, measurement_dict, state.sessions, MeasurementSchema, waited=waited
    )


Verdict = Literal["pass", "fail"]


def _filtered(
    part_id: str | None,
    serial_number: str | None,
    station: str | None,
    verdict: str | None,
    status: str | None,
    since: datetime | None,
    until: datetime | None,
):
    q = select(Measurement)
    if part_id:
        q = q.where(Measurement.part_id == part_id)
    if serial_number:
        q = q.where(Measurement.serial_number == serial_number)
    if station:
        q = q.where(Measurement.station == station)
    if verdict:
        q = q.where(Measurement.verdict == verdict)
    if status:
        q = q.where(Measurement.status == status)
    if since:
        q = q.where(Measurement.created_at >= _aware(since, "since"))
    if until:
        q = q.where(Measurement.created_at < _aware(until, "until"))
    return q


def _aware(t: datetime, field: str) -> datetime:
    if t.tzinfo is None:
        raise ApiError(422, "invalid_field", f"'{field}' needs a time zone, e.g. 2026-01-31T08:00:00Z")
    try:
        return t.astimezone(UTC)  # the stored times are UTC; 0001-01-01T00:00+14:00 has no UTC time
    except (OverflowError, ValueError):
        raise ApiError(422, "invalid_field", f"'{field}' is outside the range of dates (years 1-9999 in UTC)") from None


Filters = dict[str, Any]


def common_filters(
    part_id: Annotated[str | None, Query(max_length=64)] = None,
    serial_number: Annotated[str | None, Query(max_length=200)] = None,
    station: Annotated[str | None, Query(max_length=200)] = None,
    verdict: Verdict | None = None,
    status: Literal["queued", "running", "done", "failed"] | None = None,
    since: datetime | None = None,
    until: datetime | None = None,
) -> Filters:
    return dict(
        part_id=part_id,
        serial_number=serial_number,
        station=station,
        verdict=verdict,
        status=status,
        since=since,
        until=until,
    )


@router.get("/measurements", response_model=MeasurementPage, summary="Measurements, newest first")
def list_measurements(
    session: DbSession,
    _p: AnyRole,
    filters: Annotated[Filters, Depends(common_filters)],
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    cursor: Annotated[str | None, Query(max_length=200)] = None,
) -> dict:
    q = _filtered(**filters)
    if cursor:
        at, rid = decode_cursor(cursor)
        q = q.where(or_(Measurement.created_at < at, and_(Measurement.created_at == at, Measurement.id < str(rid))))
    rows = session.scalars(q.order_by(Measurement.created_at.desc(), Measurement.id.desc()).limit(limit + 1)).all()
    more = len(rows) > limit
    rows = rows[:limit]
    history = reviews.histories(session, [m.id for m in rows])
    return {
        "items": [{**measurement_dict(m), "reviews": history[m.id] or ([m.review] if m.review else [])} for m in rows],
        "next_cursor": encode_cursor(rows[-1].created_at, rows[-1].id) if more else None,
    }


# GET /measurements/export.csv lives in routers/exports.py (with the other exports).


def spec_limits(nominal: float | None, tol_lower: float | None, tol_upper: float | None):
    """(LSL, USL): tolerances are signed deviations from nominal, as in core.dimensions
    (pass when nominal + tol_lower <= value <= nominal + tol_upper): -0.05/+0.05 is
    nominal ± 0.05; +0.01/+0.05 is a one-sided band above the nominal. Rounded to 1e-9
    (so 16 - 0.05 reads 15.95)."""
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
               for v in (nominal, tol_lower, tol_upper)):
        return None, None
    return round(nominal + tol_lower, 9), round(nominal + tol_upper, 9)


def capability(values: list[float], lsl: float | None, usl: float | None):
    """Cp = (USL-LSL)/6s, Cpk = min(USL-mean, mean-LSL)/3s with the sample std s (n-1)."""
    n = len(values)
    if n == 0:
        return None, None, None, None
    mean = math.fsum(values) / n
    if n < 2:
        return mean, None, None, None
    std = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1))
    if lsl is None or usl is None or std == 0:
        return mean, std, None, None
    return mean, std, (usl - lsl) / (6 * std), min(usl - mean, mean - lsl) / (3 * std)


@router.get("/measurements/trend", response_model=Trend, summary="One dimension over time, with Cp/Cpk",
            description="Done measurements of the part, oldest first, of one part-program version (the newest "
            "unless `part_version` is given); records rejected in review are left out. Cp/Cpk use the limits "
            "of the newest point's dimension: LSL = nominal + tol_lower, USL = nominal + tol_upper, and the "
            "sample standard deviation (see GET /spc for I-MR charts, Cp/Cpk from MR/d2, Pp/Ppk). "
            + TOLERANCE_CONVENTION)
def trend(
    session: DbSession,
    _p: AnyRole,
    part_id: Annotated[str, Query(max_length=64)],
    dimension: Annotated[str, Query(max_length=200)],
    since: datetime | None = None,
    until: datetime | None = None,
    part_version: Annotated[int | None, Query(ge=1)] = None,
    all_versions: Annotated[bool, Query(description="points of every version (each with its own limits); "
                                              "the statistics stay those of `part_version`")] = False,
    limit: Annotated[int, Query(ge=2, le=100_000)] = 10_000,
) -> dict:
    chosen, versions, excluded, series, by_version = select_series(
        session, part_id, dimension, part_version,
        _aware(since, "since") if since else None, _aware(until, "until") if until else None, limit,
    )
    shown = sorted((x for v in by_version.values() for x in v), key=lambda md: (md[0].created_at, md[0].id)) \
        if all_versions else series

    def point(m, d):
        lo, hi = spec_limits(d.get("nominal"), d.get("tol_lower"), d.get("tol_upper"))
        return {"measurement_id": m.id, "created_at": m.created_at, "value": float(d["value"]), "pass": d.get("pass"),
                "part_version": m.part_version, "lower_limit": lo, "upper_limit": hi}

    points = [point(m, d) for m, d in shown]
    spec = series[-1][1] if series else {}
    nominal, tl, tu = spec.get("nominal"), spec.get("tol_lower"), spec.get("tol_upper")
    lsl, usl = spec_limits(nominal, tl, tu)
    mean, std, cp, cpk = capability([float(d["value"]) for _m, d in series], lsl, usl)
    return {
        "part_id": part_id,
        "dimension": dimension,
        "part_version": chosen,
        "versions": versions,
        "excluded_rejected": excluded,
        "points": points,
        "nominal": nominal,
        "tol_lower": tl,
        "tol_upper": tu,
        "lower_limit": lsl,
        "upper_limit": usl,
        "mean": mean,
        "std": std,
        "cp": cp,
        "cpk": cpk,
        "n": len(series),
    }


def _get(session: Session, measurement_id: str) -> Measurement:
    m = session.get(Measurement, measurement_id)
    if m is None:
        raise ApiError(404, "measurement_not_found", f"no measurement with id {measurement_id!r}")
    return m


@router.get("/measurements/{measurement_id}", response_model=MeasurementSchema, summary="One measurement")
def get_measurement(measurement_id: IdPath, session: DbSession, _p: AnyRole) -> Response:
    with gc_paused():  # the record's JSON parsed (sheetgauge.gcpause)
        m = _get(session, measurement_id)
    return schema_response(MeasurementSchema, with_reviews(session, measurement_dict(m, job_attempts(session, m.id)), m))


@router.get(
    "/measurements/{measurement_id}/image",
    response_class=Response,
    responses={200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}}, "description": "8-bit PNG"}},
    summary="The measured image as an 8-bit PNG (for display)",
)
def get_measurement_image(measurement_id: IdPath, state: State, _p: AnyRole) -> Response:
    with state.sessions() as s:
        m = _get(s, measurement_id)
        meta = s.get(StoredImage, m.image_sha256)
        sha, fmt = meta.sha256, meta.format
    png = _display_png(state, sha, fmt)
    return Response(png, media_type="image/png", headers={"Cache-Control": "private, max-age=86400"})


def _display_png(state, sha: str, fmt: str) -> bytes:
    try:
        data = state.images.get(sha, fmt)
    except OSError as exc:  # missing or corrupted file in the image store
        raise ApiError(500, "image_store_error", f"the stored image {sha} cannot be read: {exc}") from None
    return to_display_png(decode(data, state.settings.max_pixels).grey)


@router.post("/measurements/{measurement_id}/review", response_model=MeasurementSchema, summary="QA review")
def review(measurement_id: IdPath, body: ReviewIn, session: DbSession, principal: Reviewer) -> dict:
    m = _get(session, measurement_id)
    if m.status != "done":
        raise ApiError(409, "not_reviewable", f"measurement {m.id} is {m.status}; only done measurements are reviewed")
    # The history keeps every review (store/reviews.py); `review` shows the latest.
    if not reviews.history(session, m.id) and m.review:
        reviews.add_review(session, m.id, m.review["decision"], m.review.get("comment", ""), m.review.get("by", ""))
    m.review = reviews.add_review(session, m.id, body.decision, body.comment, principal.name)
    audit.record(
        session,
        actor=principal.name,
        actor_role=principal.role,
        action="measurement.review",
        object_type="measurement",
        object_id=m.id,
        details={"decision": body.decision, "comment": body.comment},
    )
    emit(session, "measurement.reviewed", {**measurement_data(m), "review": m.review})  # webhooks: same transaction
    session.commit()
    return with_reviews(session, measurement_dict(m, job_attempts(session, m.id)), m)


def with_reviews(session: Session, out: dict, m: Measurement) -> dict:
    """Add ``reviews``, the review history (oldest first), to a measurement's dict."""
    out["reviews"] = reviews.history(session, m.id, m.review)
    return out


@router.delete(
    "/measurements/{measurement_id}",
    response_model=MeasurementSchema,
    summary="Cancel a queued measurement",
    description="A measurement still `queued` is cancelled: it becomes `failed` with `error_code` "
    "`cancelled` and no worker runs it. One already running or finished is not changed (409 "
    "`not_cancellable`). The record stays (the audit log keeps who cancelled it).",
)
def cancel_measurement(measurement_id: IdPath, state: State, principal: Measurer) -> dict:
    from sheetgauge.jobs import lifecycle

    with state.sessions() as s:
        _get(s, measurement_id)
    before = lifecycle.cancel(state.sessions, "measurement", measurement_id)
    if before != "queued":
        with state.sessions() as s:
            status = _get(s, measurement_id).status
        raise ApiError(409, "not_cancellable", f"measurement {measurement_id} is {status}; only a queued one can be cancelled")
    with state.sessions() as s:
        m = _get(s, measurement_id)
        audit.record(s, actor=principal.name, actor_role=principal.role, action="measurement.cancel",
                     object_type="measurement", object_id=m.id, details={})
        s.commit()
        return with_reviews(s, measurement_dict(m, job_attempts(s, m.id)), m)
