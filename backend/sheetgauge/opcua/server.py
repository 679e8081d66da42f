"""An OPC UA server beside the REST API, for PLCs and MES that speak OPC UA.

Address space (namespace ``urn:sheetgauge``, string node ids, all read-only but the method):

    Objects/SheetGauge/Stations/<station>/
        State              String   idle | capturing | measuring | error (this server's station);
                                    for other stations seen in measurements: "remote"
        LastError          String   the last capture error ("" when none)
        LastResult/
            MeasurementId  String
            Status         String   done | failed | queued | running
            Verdict        String   pass | fail | indeterminate | incomplete | "" (no part program)
            PartName, PartId, SerialNumber, FinishedAt (String, ISO 8601 UTC)
            DimensionNames String[] / DimensionValues Double[] / DimensionStates String[]
            Units          String   mm | px
        StartCapture(PartId String, SerialNumber String, CalibrationId String, ThicknessMm Double)
            -> (MeasurementId String, ErrorCode String, Message String)
            (only on this server's station; "" means "not given", ThicknessMm < 0 means "not given")

Node ids read ``ns=<idx>;s=Stations/<station>/LastResult/Verdict``. StartCapture calls
``devices.capture_measurement``, the same function as ``POST /captures``, as the principal
``opcua`` (role operator). Sessions need a user name and, as password, an API key of role
operator or admin (anonymous sessions are refused). The values are refreshed every
``REFRESH_S`` from the database.
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
from typing import Any

from sqlalchemy import func, select

from sheetgauge.api.auth import Principal
from sheetgauge.store.db import session_scope
from sheetgauge.store.keys import find_key
from sheetgauge.store.models import Measurement

log = logging.getLogger("sheetgauge.opcua")

NAMESPACE = "urn:sheetgauge"
REFRESH_S = 0.5  # how stale a value may be: a PLC polls at about this rate
MAX_STATIONS = 32  # station objects published (the newest ones)
MAX_DIMENSIONS = 200  # entries of the dimension arrays
CAPTURE_ROLES = ("operator", "admin")
START_TIMEOUT_S = 30.0


def last_results(sessions, station_names_limit: int = MAX_STATIONS) -> dict[str, dict[str, Any]]:
    """{station: its newest finished (or running) measurement as a small dict}."""
    from sheetgauge.reports.record import dimension_view

    out: dict[str, dict[str, Any]] = {}
    with session_scope(sessions) as s:
        newest = (select(Measurement.station, func.max(Measurement.created_at).label("at"))
                  .where(Measurement.station.is_not(None)).group_by(Measurement.station)
                  .order_by(func.max(Measurement.created_at).desc()).limit(station_names_limit)).subquery()
        rows = s.scalars(select(Measurement).join(newest, (Measurement.station == newest.c.station)
                                                   & (Measurement.created_at == newest.c.at))).all()
        for m in rows:
            res = m.result or {}
            dims = [dimension_view(i, d) for i, d in enumerate(res.get("dimensions") or []) if isinstance(d, dict)]
            dims = dims[:MAX_DIMENSIONS]
            out[m.station] = {
                "MeasurementId": m.id, "Status": m.status, "Verdict": m.verdict or res.get("verdict") or "",
                "PartName": (m.part_program or {}).get("name") or "", "PartId": m.part_id or "",
                "SerialNumber": m.serial_number or "", "Units": m.units,
                "FinishedAt": m.finished_at.isoformat() if m.finished_at else "",
                "DimensionNames": [d.name for d in dims],
                "DimensionValues": [d.value if d.value is not None else math.nan for d in dims],
                "DimensionStates": [d.state or "" for d in dims],
            }
    return out


class _KeyUsers:
    """asyncua user manager: the password is an API key of a role that may capture."""

    def __init__(self, state):
        self.state = state

    def get_user(self, iserver, username=None, password=None, certificate=None):
        from asyncua.crypto.permission_rules import User, UserRole

        if not password:
            return None
        admin = self.state.settings.admin_key
        if admin and password == admin:
            return User(role=UserRole.User, name=username or "admin")
        with session_scope(self.state.sessions) as s:
            rec = find_key(s, password)
            if rec is None or rec.role not in CAPTURE_ROLES:
                return None
            return User(role=UserRole.User, name=rec.name)


_RESULT_STRINGS = ("MeasurementId", "Status", "Verdict", "PartName", "PartId", "SerialNumber", "FinishedAt", "Units")


class _StationTree:
    """The ``Stations`` folder's objects, made when a station is first seen (this
    server's own station also carries the StartCapture method)."""

    def __init__(self, folder, idx: int, own: str, capture):
        self.folder = folder
        self.idx = idx
        self.own = own
        self.capture = capture
        self.nodes: dict[str, dict[str, Any]] = {}

    async def node(self, name: str) -> dict[str, Any]:
        """``{variable name: node}`` of station ``name``'s object, made if need be."""
        from asyncua import ua
        from asyncua.common.methods import uamethod

        if name in self.nodes:
            return self.nodes[name]
        idx = self.idx
        base = f"Stations/{name}"
        obj = await self.folder.add_object(ua.NodeId(base, idx), ua.QualifiedName(name, idx))
        n: dict[str, Any] = {
            "State": await obj.add_variable(ua.NodeId(f"{base}/State", idx), ua.QualifiedName("State", idx),
                                            "idle" if name == self.own else "remote", ua.VariantType.String),
            "LastError": await obj.add_variable(ua.NodeId(f"{base}/LastError", idx),
                                                ua.QualifiedName("LastError", idx), "", ua.VariantType.String),
        }
        res = await obj.add_object(ua.NodeId(f"{base}/LastResult", idx), ua.QualifiedName("LastResult", idx))
        for key in _RESULT_STRINGS:
            n[key] = await res.add_variable(ua.NodeId(f"{base}/LastResult/{key}", idx), ua.QualifiedName(key, idx),
                                            "", ua.VariantType.String)
        for key, vt in (("DimensionNames", ua.VariantType.String), ("DimensionValues", ua.VariantType.Double),
                        ("DimensionStates", ua.VariantType.String)):
            n[key] = await res.add_variable(ua.NodeId(f"{base}/LastResult/{key}", idx), ua.QualifiedName(key, idx),
                                            ua.Variant([], vt))
        if name == self.own:
            await obj.add_method(
                ua.NodeId(f"{base}/StartCapture", idx), ua.QualifiedName("StartCapture", idx), uamethod(self.capture),
                [ua.VariantType.String, ua.VariantType.String, ua.VariantType.String, ua.VariantType.Double],
                [ua.VariantType.String, ua.VariantType.String, ua.VariantType.String])
        self.nodes[name] = n
        return n


class OpcUaAdapter:
    """The OPC UA server in a thread with its own event loop (the app's loop stays free)."""

    def __init__(self, app):
        self.app = app
        self.state = app.state.sheetgauge
        self.endpoint = self.state.settings.opcua_endpoint
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self.station_state = "idle"
        self.last_error = ""

    def start(self) -> None:
        self._thread = threading.Thread(target=self._thread_main, name="sheetgauge-opcua", daemon=True)
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT_S):
            raise RuntimeError(f"the OPC UA server did not start within {START_TIMEOUT_S:g} s")
        if self._error is not None:
            raise RuntimeError(f"the OPC UA server cannot start on {self.endpoint}: {self._error}") from self._error

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=15)

    def _thread_main(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # reported to start() or logged
            if not self._ready.is_set():
                self._error = exc
                self._ready.set()
            else:
                log.exception("the OPC UA server stopped")

    async def _main(self) -> None:
        from asyncua import Server, ua

        server = Server(user_manager=_KeyUsers(self.state))
        await server.init()
        server.set_endpoint(self.endpoint)
        server.set_server_name("SheetGauge")
        server.set_identity_tokens([ua.UserNameIdentityToken])  # no anonymous sessions
        idx = await server.register_namespace(NAMESPACE)
        root = await server.nodes.objects.add_object(ua.NodeId("SheetGauge", idx), ua.QualifiedName("SheetGauge", idx))
        stations = await root.add_folder(ua.NodeId("Stations", idx), ua.QualifiedName("Stations", idx))
        tree = _StationTree(stations, idx, self.state.settings.station_name, self._capture)
        await tree.node(tree.own)
        async with server:
            self._ready.set()
            while not self._stop.is_set():
                try:
                    await self._refresh(tree)
                except Exception:  # the database may be briefly unavailable: keep serving the last values
                    log.exception("OPC UA refresh failed")
                await asyncio.sleep(REFRESH_S)

    async def _refresh(self, tree: _StationTree) -> None:
        """Write every station's last result from the database, and this station's state."""
        from asyncua import ua

        results = await asyncio.to_thread(last_results, self.state.sessions)
        for name, values in results.items():
            if name not in tree.nodes and len(tree.nodes) >= MAX_STATIONS:
                continue
            n = await tree.node(name)
            for key, value in values.items():
                vt = ua.VariantType.Double if key == "DimensionValues" else ua.VariantType.String
                await n[key].write_value(ua.Variant(value, vt))
        own = tree.nodes[tree.own]
        own_status = results.get(tree.own, {}).get("Status")
        state = self.station_state
        if state == "idle" and own_status in ("queued", "running"):
            state = "measuring"
        await own["State"].write_value(ua.Variant(state, ua.VariantType.String))
        await own["LastError"].write_value(ua.Variant(self.last_error, ua.VariantType.String))

    async def _capture(self, parent, part_id: str, serial: str, calibration_id: str, thickness_mm: float):
        """StartCapture: the same service function as POST /captures."""
        from sheetgauge.api.errors import ApiError
        from sheetgauge.api.routers.devices import CaptureIn, capture_measurement

        principal = Principal(None, "opcua", "operator")
        try:
            body = CaptureIn(part_id=part_id or None, serial_number=serial or None, calibration_id=calibration_id or None,
                             thickness_mm=thickness_mm if thickness_mm is not None and thickness_mm >= 0 else None)
        except ValueError as exc:
            return "", "invalid_input", str(exc)[:500]
        self.station_state, self.last_error = "capturing", ""
        session = self.state.sessions()
        try:
            m, _capture = await capture_measurement(self.app, self.state, session, principal, body)
        except ApiError as exc:
            self.station_state, self.last_error = "error", f"{exc.code}: {exc.message}"
            return "", exc.code, exc.message
        except Exception as exc:  # a device error the route would map too: answered, never raised to the PLC
            log.exception("OPC UA capture failed")
            self.station_state, self.last_error = "error", str(exc)
            return "", getattr(exc, "code", "capture_failed"), str(exc)[:500]
        finally:
            session.close()
        self.station_state = "idle"
        return m.id, "", ""


def on_startup(app) -> None:
    state = app.state.sheetgauge
    if not state.settings.opcua_enabled:
        return
    try:
        import asyncua  # noqa: F401
    except ImportError:
        raise RuntimeError("SHEETGAUGE_OPCUA_ENABLED=true needs the 'opcua' extra: pip install 'sheetgauge[opcua]'") from None
    from sheetgauge.api.routers.devices import station_of

    logging.getLogger("asyncua").setLevel(logging.WARNING)  # its INFO lines flood the server log
    station_of(app)  # build the station now: a PLC's first StartCapture must not wait for it
    adapter = OpcUaAdapter(app)
    adapter.start()
    app.state.sheetgauge_opcua = adapter


def on_shutdown(app) -> None:
    adapter = getattr(app.state, "sheetgauge_opcua", None)
    if adapter is not None:
        adapter.stop()
        app.state.sheetgauge_opcua = None
