from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path
from sqlalchemy import select

from sheetgauge.api.auth import Principal, require_roles
from sheetgauge.api.deps import DbSession
from sheetgauge.api.errors import ApiError
from sheetgauge.api.routers._common import make_router
from sheetgauge.api.schemas import KeyCreate, KeyCreated, KeyList
from sheetgauge.store import audit
from sheetgauge.store.keys import create_key
from sheetgauge.store.models import ApiKey, utcnow

router = make_router("keys")
Admin = Annotated[Principal, Depends(require_roles("admin"))]


def _out(k: ApiKey) -> dict:
    return {
        "id": k.id,
        "name": k.name,
        "role": k.role,
        "prefix": k.prefix,
        "created_at": k.created_at,
        "created_by": k.created_by,
    }


@router.post("/keys", response_model=KeyCreated, status_code=201, summary="Create an API key (shown once)")
def post_key(body: KeyCreate, session: DbSession, principal: Admin) -> dict:
    new = create_key(session, body.name, body.role, created_by=principal.name)
    audit.record(
        session,
        actor=principal.name,
        actor_role=principal.role,
        action="key.create",
        object_type="api_key",
        object_id=new.record.id,
        details={"name": body.name, "role": body.role},
    )
    session.commit()
    return {**_out(new.record), "key": new.key}


@router.get("/keys", response_model=KeyList, summary="List active API keys")
def list_keys(session: DbSession, _p: Admin) -> dict:
    rows = session.scalars(
        select(ApiKey).where(ApiKey.revoked_at.is_(None)).order_by(ApiKey.created_at.desc())
    ).all()
    return {"items": [_out(k) for k in rows]}


@router.delete("/keys/{key_id}", status_code=204, summary="Revoke an API key")
def delete_key(key_id: Annotated[str, Path(max_length=64)], session: DbSession, principal: Admin) -> None:
    k = session.get(ApiKey, key_id)
    if k is None or k.revoked_at is not None:
        raise ApiError(404, "key_not_found", f"no active API key with id {key_id!r}")
    if principal.key_id == k.id:
        raise ApiError(409, "cannot_revoke_own_key", "a key cannot revoke itself; use another admin key")
    k.revoked_at = utcnow()
    audit.record(
        session,
        actor=principal.name,
        actor_role=principal.role,
        action="key.delete",
        object_type="api_key",
        object_id=k.id,
        details={"name": k.name, "role": k.role},
    )
    session.commit()
