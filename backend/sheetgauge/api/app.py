"""The FastAPI application factory."""

from __future__ import annotations

import importlib
import logging
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import HTMLResponse
from starlette.concurrency import run_in_threadpool
from starlette.routing import Match, Mount
from starlette.staticfiles import StaticFiles

from sheetgauge import __version__
from sheetgauge.api import docs, errors
from sheetgauge.api.deps import AppState
from sheetgauge.api.guard import RequestGuard
from sheetgauge.api.routers import ROUTERS
from sheetgauge.api.textpolicy import install_strict_form_decoding
from sheetgauge.settings import Settings
from sheetgauge.store.db import make_engine, make_sessionmaker
from sheetgauge.store.imagestore import ImageStore
from sheetgauge.store.migrate import upgrade

log = logging.getLogger("sheetgauge")

STATIC_DIR = Path(__file__).resolve().parent.parent / "static"
_NOT_STATIC = ("/api/", "/docs", "/redoc", "/openapi.json", docs.ASSETS_URL)

DESCRIPTION = """Backlit sheet-metal part metrology. Contract: docs/api.md of the repository (paths, fields, units).

Every endpoint except `GET /api/v1/health` needs `Authorization: Bearer <api key>`;
errors are `{"error": {"code", "message"}}`. Measurements and calibrations are jobs:
POST answers 201 with the finished record or 202 while it is queued/running; poll
`GET` on the record until `status` is `done` or `failed`.
"""


class _FrontendMount(Mount):
    """The built frontend at ``/``, but never shadowing the API (keeps 404/405 JSON)."""

    def matches(self, scope):
        path = scope.get("path", "")
        if scope["type"] == "http" and (path == "/api" or path.startswith(_NOT_STATIC)):
            return Match.NONE, {}
        return super().matches(scope)


class _Frontend(StaticFiles):
    async def get_response(self, path, scope):
        if path in ("", ".", "index.html") and not (STATIC_DIR / "index.html").exists():
            return HTMLResponse(
                "<!doctype html><title>SheetGauge</title><h1>SheetGauge</h1>"
                "<p>The frontend is not built (run <code>make frontend</code>). "
                "The API is at <a href='/docs'>/docs</a>.</p>"
            )
        return await super().get_response(path, scope)


def create_app(settings: Settings | None = None, *, run_jobs: bool = True, migrate: bool = True) -> FastAPI:
    """Build the app. ``run_jobs`` starts the worker pool with the app's lifespan."""
    settings = settings or Settings()
    settings.ensure_dirs()
    engine = make_engine(settings.resolved_database_url)
    if migrate:
        upgrade(engine)
    state = AppState(settings, engine, make_sessionmaker(engine), ImageStore(settings.images_dir))
    modules = [importlib.import_module(f"sheetgauge.api.routers.{name}") for name in ROUTERS]
    app = FastAPI(
        title="SheetGauge",
        version=__version__,
        description=DESCRIPTION,
        lifespan=_lifespan(state, modules, run_jobs),
        docs_url=None,  # self-hosted assets instead of a CDN: api/docs.py
        redoc_url=None,
    )
    app.state.sheetgauge = state
    errors.install(app)
    install_strict_form_decoding()
    docs.install(app)
    for module in modules:
        app.include_router(module.router)
    # Prometheus' default path; the same as GET /api/v1/metrics (no key: for the scraper)
    app.add_api_route("/metrics", importlib.import_module("sheetgauge.api.routers.health").metrics, include_in_schema=False)
    app.router.routes.append(_FrontendMount("/", app=_Frontend(directory=STATIC_DIR, html=True, check_dir=False), name="frontend"))
    # auth, then headers, then sizes, before any route reads the body (api/guard.py)
    app.add_middleware(RequestGuard, routes=[r for module in modules for r in module.router.routes])
    return app


def _lifespan(state: AppState, modules: list, run_jobs: bool):
    """The app's lifespan: the job queue (with ``run_jobs``) and the routers' own
    background services start with it; they, the queue and the engine stop after it."""

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        await _start(app, state, modules, run_jobs)
        try:
            yield
        finally:
            await _stop(app, state, modules)

    return lifespan


async def _start(app: FastAPI, state: AppState, modules: list, run_jobs: bool) -> None:
    if run_jobs:
        from sheetgauge.jobs.queue import make_job_queue

        state.runner = make_job_queue(state.settings, state.sessions)
        await run_in_threadpool(state.runner.start)
    for module in modules:
        # a router may start a background service (webhook deliveries, the OPC UA server)
        start = getattr(module, "on_app_startup", None)
        if start is not None:
            await run_in_threadpool(start, app)
    if state.settings.workers > 0:
        # FastAPI builds /openapi.json on its first request, on the event loop (a
        # second or more for the typed records, blocking every request meanwhile):
        # a serving app builds it before it answers, off the loop
        await run_in_threadpool(app.openapi)


async def _stop(app: FastAPI, state: AppState, modules: list) -> None:
    for module in modules:
        # a router may own resources (the devices router: the station's devices)
        hook = getattr(module, "on_app_shutdown", None) or getattr(module, "close_station", None)
        if hook is not None:
            try:
                await run_in_threadpool(hook, app)
            except Exception:
                log.exception("shutdown hook of %s failed", module.__name__)
    if state.runner is not None:
        await run_in_threadpool(state.runner.stop)
        state.runner = None
    state.engine.dispose()
