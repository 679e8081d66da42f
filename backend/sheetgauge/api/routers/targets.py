"""Target detection on one image (synchronous: detection is quick, and runs in a thread
so the event loop stays free)."""

from __future__ import annotations

import dataclasses
import importlib
from typing import Annotated, Literal

from fastapi import Depends, File, Form, UploadFile
from starlette.concurrency import run_in_threadpool

from sheetgauge.api.auth import Principal, require_roles
from sheetgauge.api.deps import State
from sheetgauge.api.errors import ApiError
from sheetgauge.api.routers._common import make_router
from sheetgauge.api.schemas import DetectedTargets
from sheetgauge.api.services import ingest_image, read_upload
from sheetgauge.jobs.tasks import jsonable

router = make_router("targets")
AnyRole = Annotated[Principal, Depends(require_roles("operator", "qa", "mes", "admin"))]

# kind -> (module, detect function)
DETECTORS = {
    "coded": ("sheetgauge.core.targets.coded", "detect_coded_targets"),
    "circles": ("sheetgauge.core.targets.circle_grid", "detect_circles"),
    # with rows and cols: the ordered grid, each item with its row and col
    "grid": ("sheetgauge.core.targets.circle_grid", "detect_circle_grid"),
}


def _detector(kind: str):
    module_name, func_name = DETECTORS[kind]
    kind = kind if kind != "grid" else "circles"
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ApiError(503, "core_unavailable", f"target detection '{kind}' is not available: {exc}") from None
    func = getattr(module, func_name, None)
    if func is None:
        raise ApiError(503, "core_unavailable", f"{module_name}.{func_name} is not available")
    return func


def _item(obj) -> dict:
    if hasattr(obj, "to_dict"):
        return jsonable(obj.to_dict())
    if dataclasses.is_dataclass(obj):
        return jsonable(dataclasses.asdict(obj))
    return jsonable(dict(obj))


def _run(func, image, extra: dict) -> list[dict]:
    kwargs = {k: v for k, v in extra.items() if v is not None}
    return [_item(t) for t in func(image, **kwargs)]


@router.post("/targets/detect", response_model=DetectedTargets, summary="Detect calibration targets in an image")
async def detect(
    state: State,
    _p: AnyRole,
    image: Annotated[UploadFile, File()],
    kind: Annotated[Literal["coded", "circles"], Form()],
    rows: Annotated[int | None, Form(ge=2, le=1000, description="circle grid rows (optional)")] = None,
    cols: Annotated[int | None, Form(ge=2, le=1000, description="circle grid columns (optional)")] = None,
) -> dict:
    if (rows is None) != (cols is None):
        raise ApiError(422, "invalid_field", "send both 'rows' and 'cols' (an ordered circle grid) or neither")
    if rows is not None and kind != "circles":
        raise ApiError(422, "invalid_field", "'rows' and 'cols' apply to kind=circles only")
    # the first call imports the detector module (and OpenCV): not on the event loop
    func = await run_in_threadpool(_detector, "grid" if rows is not None else kind)
    data = await read_upload(state, image, "image")
    img = await ingest_image(state, data, "image")
    grey = img.decoded.grey
    try:
        items = await run_in_threadpool(_run, func, grey, {"rows": rows, "cols": cols})
    except ValueError as exc:
        raise ApiError(422, "invalid_input", str(exc)) from None
    return {"targets": items}
