"""Bits every router uses."""

from __future__ import annotations

from fastapi import APIRouter

from sheetgauge.api.schemas import ErrorResponse

API_PREFIX = "/api/v1"

_DESCRIPTIONS = {
    400: "Malformed request",
    401: "Missing or unknown API key",
    403: "The key's role may not do this",
    404: "No such resource",
    409: "Conflict with the current state (e.g. no active calibration)",
    413: "Upload or image too large",
    415: "Not a supported image format",
    422: "Invalid input",
    500: "Internal error (the server log has the details)",
    503: "A needed component is not available (e.g. core_unavailable)",
}

ERROR_RESPONSES = {code: {"model": ErrorResponse, "description": d} for code, d in _DESCRIPTIONS.items()}


def make_router(tag: str) -> APIRouter:
    return APIRouter(prefix=API_PREFIX, tags=[tag], responses=ERROR_RESPONSES)
