"""Command line: ``python -m sheetgauge run | worker | migrate | copy-db | create-key | create-user | rotate-admin-key``.

``run`` applies the migrations, makes sure there is an admin key (made and printed once, at
the first start; it lasts across restarts until ``rotate-admin-key``), prints the URL, and
serves the app with uvicorn. Settings come from ``SHEETGAUGE_*`` variables.
"""

from __future__ import annotations

import argparse
import sys

from sheetgauge import __version__


def _settings():
    from pydantic import ValidationError

    from sheetgauge.settings import Settings

    try:
        return Settings()
    except ValidationError as exc:
        lines = [f"  SHEETGAUGE_{'_'.join(str(p) for p in e['loc']).upper()}: {e['msg']}" for e in exc.errors()]
        sys.exit("invalid settings:\n" + "\n".join(lines))


def _migrate(settings) -> None:
    from sheetgauge.store.db import make_engine
    from sheetgauge.store.migrate import current_revision, upgrade

    settings.ensure_dirs()
    engine = make_engine(settings.resolved_database_url)
    before = current_revision(engine)
    upgrade(engine)
    after = current_revision(engine)
    engine.dispose()
    url = settings.resolved_database_url
    shown = url if url.startswith("sqlite") else url.split("@")[-1]
    if before == after:
        print(f"database {shown}: schema up to date (revision {after})", flush=True)
    else:
        print(f"database {shown}: migrated {before or 'empty'} -> {after}", flush=True)


def cmd_migrate(_args) -> int:
    _migrate(_settings())
    return 0


def cmd_create_key(args) -> int:
    from sheetgauge.store import audit
    from sheetgauge.store.db import make_engine, make_sessionmaker, session_scope
    from sheetgauge.store.keys import create_key

    settings = _settings()
    _migrate(settings)
    engine = make_engine(settings.resolved_database_url)
    with session_scope(make_sessionmaker(engine)) as s:
        new = create_key(s, args.name, args.role, created_by="command line")
        audit.record(
            s, actor="command line", actor_role=None, action="key.create", object_type="api_key",
            object_id=new.record.id, details={"name": args.name, "role": args.role},
        )
    engine.dispose()
    print(new.key)
    return 0


def _engine_and_sessions(settings):
    from sheetgauge.store.db import make_engine, make_sessionmaker

    engine = make_engine(settings.resolved_database_url)
    return engine, make_sessionmaker(engine)


def cmd_rotate_admin_key(_args) -> int:
    from sheetgauge.store import audit
    from sheetgauge.store.db import session_scope
    from sheetgauge.store.keys import rotate_bootstrap_key

    settings = _settings()
    _migrate(settings)
    engine, sessions = _engine_and_sessions(settings)
    with session_scope(sessions) as s:
        new = rotate_bootstrap_key(s)
        audit.record(
            s, actor="command line", actor_role=None, action="key.rotate_admin", object_type="api_key",
            object_id=new.record.id, details={"name": new.record.name, "role": "admin"},
        )
    engine.dispose()
    print("new admin API key (the previous one no longer works; it is shown only now):", flush=True)
    print(new.key)
    return 0


def _read_secret(prompt: str, from_stdin: bool) -> str:
    if from_stdin:
        return sys.stdin.readline().rstrip("\r\n")
    import getpass

    first = getpass.getpass(prompt)
    if getpass.getpass("again: ") != first:
        sys.exit("the two entries differ; nothing was created")
    return first


def cmd_create_user(args) -> int:
    from sheetgauge.store import audit
    from sheetgauge.store.db import session_scope
    from sheetgauge.store.people import create_user, find_user

    settings = _settings()
    _migrate(settings)
    password = _read_secret(f"password for {args.username}: ", args.password_stdin)
    pin = None
    if args.pin:
        pin = _read_secret("PIN (4-6 digits): ", args.password_stdin)
    engine, sessions = _engine_and_sessions(settings)
    try:
        with session_scope(sessions) as s:
            if find_user(s, args.username) is not None:
                sys.exit(f"there is already a user called {args.username!r}")
            try:
                u = create_user(s, args.username, args.name or args.username, args.role, password, pin=pin,
                                created_by="command line")
            except ValueError as exc:
                sys.exit(f"not created: {exc}")
            audit.record(
                s, actor="command line", actor_role=None, action="user.create", object_type="user", object_id=u.id,
                details={"username": u.username, "name": u.display_name, "role": u.role, "pin": pin is not None},
            )
    finally:
        engine.dispose()
    print(f"user {args.username} ({args.role}) created: sign in at the SheetGauge URL with this name and password")
    return 0


def _startup_keys(settings):
    """At startup: how many user accounts there are, and the admin key's state: the new
    key made now (the first start, or after the old one was lost) or the prefix of the
    one kept from before (both None when SHEETGAUGE_ADMIN_KEY sets it)."""
    from sqlalchemy import func, select

    from sheetgauge.store import audit
    from sheetgauge.store.db import make_engine, make_sessionmaker, session_scope
    from sheetgauge.store.keys import live_bootstrap_key, rotate_bootstrap_key
    from sheetgauge.store.people import User

    engine = make_engine(settings.resolved_database_url)
    with session_scope(make_sessionmaker(engine)) as s:
        users = s.scalar(select(func.count()).select_from(User)) or 0
        kept = None if settings.admin_key else live_bootstrap_key(s)
        new = None
        if not settings.admin_key and kept is None:
            new = rotate_bootstrap_key(s)
            audit.record(
                s, actor="sheetgauge run", actor_role=None, action="key.create", object_type="api_key",
                object_id=new.record.id, details={"name": new.record.name, "role": "admin", "startup": True},
            )
        kept_prefix = kept.prefix if kept is not None else None
    engine.dispose()
    return users, new, kept_prefix


def _key_lines(settings, users: int, new, kept_prefix: str | None) -> str:
    """What the startup banner says about the admin key and the first user account."""
    if settings.admin_key:
        key_line = "admin API key: the value of SHEETGAUGE_ADMIN_KEY"
    elif new is not None:
        key_line = (
            f"admin API key: {new.key}\n"
            "  (made now, shown only this once: keep it. It stays valid across restarts; only its hash\n"
            "   is stored. A new one: python -m sheetgauge rotate-admin-key)"
        )
    else:
        key_line = (
            f"admin API key: the one printed at the first start (begins with {kept_prefix}…; only its hash is\n"
            "  stored). Lost it? python -m sheetgauge rotate-admin-key  (prints a new one, the old one stops working)"
        )
    if users == 0:
        key_line += (
            "\nno user accounts yet: create the first admin with\n"
            "  python -m sheetgauge create-user --username NAME --role admin\n"
            "  (or sign in with the admin API key and add people under Admin)"
        )
    return key_line


def cmd_run(_args) -> int:
    import logging

    settings = _settings()  # before the app's imports (seconds): invalid settings stop at once
    import uvicorn

    from sheetgauge.api.app import create_app
    from sheetgauge.api.serverproto import protocol_class

    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("alembic").setLevel(logging.WARNING)  # the migrate line below says it
    print(f"SheetGauge {__version__}", flush=True)
    print(f"data folder: {settings.data_dir.resolve()}", flush=True)
    _migrate(settings)
    key_line = _key_lines(settings, *_startup_keys(settings))
    jobs = (f"workers: {settings.workers}" if settings.job_queue == "local"
            else "jobs: fleet (procrastinate on the database; run them with python -m sheetgauge worker)")
    print(f"camera: {settings.camera_backend}, laser: {settings.laser_backend}, {jobs}", flush=True)
    print(key_line, flush=True)
    app = create_app(settings, migrate=False)
    # build the OpenAPI document now (seconds of pydantic schema work), not in the first
    # /docs or /openapi.json request, which would otherwise wait for it
    app.openapi()
    host = settings.host
    shown_host = f"[{host}]" if ":" in host else host
    print(f"SheetGauge is at http://{shown_host}:{settings.port}/  (API docs: /docs)", flush=True)
    uvicorn.run(
        app, host=host, port=settings.port, log_level=settings.log_level, timeout_graceful_shutdown=10,
        timeout_keep_alive=settings.timeout_keep_alive_s, http=protocol_class(settings.header_timeout_s),
    )
    return 0


def cmd_worker(_args) -> int:
    """A fleet worker node: runs jobs from the shared PostgreSQL (docs/fleet.md)."""
    import asyncio
    import logging

    from sheetgauge.jobs.fleet import FleetWorker, conninfo

    settings = _settings()
    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("alembic").setLevel(logging.WARNING)
    try:
        conninfo(settings.resolved_database_url)
    except ValueError as exc:
        sys.exit(str(exc))
    _migrate(settings)
    worker = FleetWorker(settings)
    print(f"SheetGauge {__version__} worker node {worker.node}; images: {settings.images_dir.resolve()}", flush=True)
    server = None
    if settings.worker_http_port:
        from sheetgauge.jobs.worker_http import serve

        server = serve(settings.host, settings.worker_http_port, worker.node, worker.metrics,
                       lambda: worker.ready and worker.database_ok())
        print(f"health, readiness and metrics at http://{settings.host}:{settings.worker_http_port}/", flush=True)
    try:
        asyncio.run(worker.run(on_ready=lambda: print("worker ready", flush=True)))
    finally:
        if server is not None:
            server.shutdown()
    return 0


def cmd_copy_db(args) -> int:
    """Copy this station's database (and images) into a new fleet database (docs/fleet.md)."""
    from pathlib import Path

    from sheetgauge.settings import Settings
    from sheetgauge.store.copydb import CopyError, copy_all
    from sheetgauge.store.db import make_engine
    from sheetgauge.store.migrate import upgrade

    settings = _settings()
    _migrate(settings)
    target_settings = Settings(**{**settings.model_dump(), "database_url": args.to})
    source, target = make_engine(settings.resolved_database_url), make_engine(target_settings.resolved_database_url)
    try:
        upgrade(target)
        report = copy_all(source, target, settings.images_dir, Path(args.images_to) if args.images_to else None)
    except CopyError as exc:
        sys.exit(f"nothing copied: {exc}")
    finally:
        source.dispose()
        target.dispose()
    for name, n in report.rows.items():
        if n:
            print(f"{name}: {n} rows", flush=True)
    if args.images_to:
        print(f"images: {report.images_copied} copied to {args.images_to}", flush=True)
        for sha in report.images_missing:
            print(f"warning: image {sha} is missing from {settings.images_dir}", flush=True)
        for sha in report.images_corrupt:
            print(f"warning: image {sha} does not match its hash: not copied", flush=True)
    return 1 if report.images_missing or report.images_corrupt else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sheetgauge", description="SheetGauge metrology workstation")
    parser.add_argument("--version", action="version", version=__version__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("run", help="migrate, ensure an admin key, serve").set_defaults(func=cmd_run)
    sub.add_parser("worker", help="fleet mode: run jobs from the shared PostgreSQL").set_defaults(func=cmd_worker)
    sub.add_parser("migrate", help="apply database migrations").set_defaults(func=cmd_migrate)
    p = sub.add_parser("copy-db", help="copy this database (and its images) into a new, empty one (e.g. PostgreSQL)")
    p.add_argument("--to", required=True, help="the target's SQLAlchemy URL, e.g. postgresql+psycopg://user:pw@host/db")
    p.add_argument("--images-to", help="also copy the image files into this image store (the fleet's shared path)")
    p.set_defaults(func=cmd_copy_db)
    p = sub.add_parser("create-key", help="create an API key and print it")
    p.add_argument("--name", required=True)
    p.add_argument("--role", required=True, choices=["operator", "qa", "mes", "admin"])
    p.set_defaults(func=cmd_create_key)
    p = sub.add_parser("create-user", help="create a user account (asks for the password)")
    p.add_argument("--username", required=True)
    p.add_argument("--name", help="shown on records (default: the username)")
    p.add_argument("--role", required=True, choices=["operator", "qa", "mes", "admin"])
    p.add_argument("--pin", action="store_true", help="also ask for a 4-6 digit PIN (operators)")
    p.add_argument("--password-stdin", action="store_true", help="read the password (then the PIN) from stdin lines")
    p.set_defaults(func=cmd_create_user)
    sub.add_parser("rotate-admin-key", help="make a new admin API key and revoke the old one").set_defaults(
        func=cmd_rotate_admin_key)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
