from __future__ import annotations

from sheetgauge.api.deps import CurrentPrincipal
from sheetgauge.api.routers._common import make_router
from sheetgauge.api.schemas import Me

router = make_router("keys")


@router.get("/me", response_model=Me, summary="The caller's key name and role")
def me(principal: CurrentPrincipal) -> dict:
    return {"name": principal.name, "role": principal.role}
