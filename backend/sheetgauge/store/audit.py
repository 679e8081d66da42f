"""The audit log: who created, reviewed, activated or deleted what, and when."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from sheetgauge.store.models import AuditEntry


def record(
    session: Session,
    *,
    actor: str,
    actor_role: str | None,
    action: str,
    object_type: str,
    object_id: str | None,
    details: dict[str, Any] | None = None,
) -> AuditEntry:
    """Add an entry in the caller's transaction (so it commits or rolls back with the change)."""
    entry = AuditEntry(
        actor=actor,
        actor_role=actor_role,
        action=action,
        object_type=object_type,
        object_id=object_id,
        details=details,
    )
    session.add(entry)
    return entry
