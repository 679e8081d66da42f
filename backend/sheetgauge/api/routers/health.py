from __future__ import annotations

from sheetgauge import __version__
from sheetgauge.api.routers._common import make_router
from sheetgauge.api.schemas import Health

router = make_router("health")


@router.get("/health", response_model=Health, summary="Liveness (no key needed)")
def health() -> dict:
    return {"status": "ok", "version": __version__}
