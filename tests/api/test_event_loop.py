"""The event loop never waits for the database, a file or heavy CPU work.

Regression: ``POST /parts`` (an async endpoint) did its SQLite transaction on the event
loop. Racing ``GET /parts`` + ``GET /calibrations`` on a cold server, its ``BEGIN
IMMEDIATE`` waited for a GET's lock while that GET needed the loop to finish: every
request stalled for SQLite's 30 s busy timeout and the POST answered 500 'database is
locked'.
"""

from __future__ import annotations

import asyncio
import io
import json
import threading

import httpx
import pytest
from sqlalchemy import event

from service_helpers import PLATE, auth, png


# far below SQLite's 30 s busy timeout: a request stuck behind a lock fails the test
CLIENT_TIMEOUT_S = 10.0


def plate_dxf(width: float, height: float, hole_d: float) -> bytes:
    import ezdxf

    doc = ezdxf.new()
    doc.modelspace().add_lwpolyline([(0, 0), (width, 0), (width, height), (0, height)], close=True)
    doc.modelspace().add_circle((width / 2, height / 2), hole_d / 2)
    buf = io.StringIO()
    doc.write(buf)
    return buf.getvalue().encode()


def test_concurrent_part_uploads_and_reads_on_a_cold_server(live_server_factory, db_url):
    server = live_server_factory(SHEETGAUGE_DATABASE_URL=db_url, SHEETGAUGE_WORKERS=1)
    n_posts = 4
    dxfs = [plate_dxf(100 + 10 * i, 60, 16 + i) for i in range(n_posts)]
    requests = [("post", i) for i in range(n_posts)]
    requests += [("get", path) for path in ("/api/v1/parts", "/api/v1/calibrations", "/api/v1/measurements") * 2]
    results: list = [None] * len(requests)
    start = threading.Barrier(len(requests))

    def run(slot: int) -> None:
        what, arg = requests[slot]
        with server.client(timeout=CLIENT_TIMEOUT_S) as c:
            start.wait()
            try:
                if what == "post":
                    results[slot] = c.post("/api/v1/parts", data={"name": f"plate {arg}", "thickness_mm": "2"},
                                           files={"dxf": (f"p{arg}.dxf", dxfs[arg], "application/dxf")})
                else:
                    results[slot] = c.get(arg)
            except httpx.HTTPError as exc:  # a stalled request times out here
                results[slot] = exc

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(requests))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    summary = [(req, r if isinstance(r, Exception) else (r.status_code, r.text[:200])) for req, r in zip(requests, results)]
    assert all(isinstance(r, httpx.Response) and 200 <= r.status_code < 300 for r in results), summary
    created = [r.json() for (what, _), r in zip(requests, results) if what == "post"]
    assert [p["source"] for p in created] == ["dxf"] * n_posts
    assert sorted(p["program"]["name"] for p in created) == [f"plate {i}" for i in range(n_posts)]
    with server.client(timeout=CLIENT_TIMEOUT_S) as c:
        names = sorted(p["name"] for p in c.get("/api/v1/parts").json()["items"])
        assert names == [f"plate {i}" for i in range(n_posts)]
        audit = c.get("/api/v1/audit").json()["items"]
        assert sorted(e["object_id"] for e in audit if e["action"] == "part.create") == sorted(p["id"] for p in created)
    assert "database is locked" not in server.log()


@pytest.fixture
def loop_watch(api, monkeypatch):
    """Record every SQL statement, image-store write and file opened on the event loop's thread."""
    import builtins

    state = api.app.state.sheetgauge
    on_loop: list[str] = []
    for mod in (builtins, io):
        real_open = mod.open

        def watched_open(file, *a, _real=real_open, **kw):
            if asyncio._get_running_loop() is not None:
                on_loop.append(f"open({file!r})")
            return _real(file, *a, **kw)

        monkeypatch.setattr(mod, "open", watched_open)

    def in_loop() -> bool:
        return asyncio._get_running_loop() is not None  # set only in the loop's own thread

    def sql(conn, cursor, statement, params, context, executemany):
        if in_loop():
            on_loop.append(statement.split("\n")[0][:120])

    event.listen(state.engine, "before_cursor_execute", sql)
    put = state.images.put

    def watched_put(*a, **kw):
        if in_loop():
            on_loop.append("ImageStore.put")
        return put(*a, **kw)

    state.images.put = watched_put
    yield on_loop
    event.remove(state.engine, "before_cursor_execute", sql)
    state.images.put = put


def test_no_endpoint_touches_the_database_or_the_image_store_on_the_event_loop(api, loop_watch):
    r = api.post("/api/v1/keys", json={"name": "op", "role": "operator"})
    assert r.status_code == 201, r.text
    op = auth(r.json()["key"])
    assert api.get("/api/v1/me", headers=op).json()["role"] == "operator"
    r = api.post("/api/v1/parts", data={"name": "json plate", "program": json.dumps(PLATE)})
    assert r.status_code == 201, r.text
    part_id = r.json()["id"]
    r = api.post("/api/v1/parts", data={"name": "dxf plate", "thickness_mm": "2"},
                 files={"dxf": ("p.dxf", plate_dxf(100, 60, 16), "application/dxf")})
    assert r.status_code == 201, r.text
    r = api.post("/api/v1/parts", data={"name": "bad"}, files={"dxf": ("p.dxf", b"not a dxf", "application/dxf")})
    assert r.status_code == 422
    r = api.post("/api/v1/measurements", headers=op, data={"calibration_id": "none", "part_id": part_id},
                 files={"image": ("p.png", png(), "image/png")})
    assert r.status_code in (201, 202), r.text
    mid = r.json()["id"]
    r = api.post("/api/v1/measurements", headers=op, data={"part_id": "nope", "calibration_id": "none"},
                 files={"image": ("p.png", png(), "image/png")})
    assert r.status_code == 404  # refused inside the transaction
    target = {"type": "circle_grid", "rows": 4, "cols": 5, "pitch_mm": 10.0, "diameter_mm": 5.0}
    files = [("images", (f"pose{i}.png", png(80, 60, seed=i), "image/png")) for i in range(3)]
    files.append(("plane_image", ("flat.png", png(80, 60, seed=9), "image/png")))
    r = api.post("/api/v1/calibrations", data={"target": json.dumps(target)}, files=files)
    assert r.status_code == 202, r.text
    r = api.post("/api/v1/targets/detect", headers=op, data={"kind": "circles"},
                 files={"image": ("t.png", png(), "image/png")})
    assert r.status_code in (200, 422, 503), r.text
    for path in ("/api/v1/parts", f"/api/v1/parts/{part_id}", "/api/v1/calibrations", "/api/v1/measurements",
                 f"/api/v1/measurements/{mid}", "/api/v1/measurements/export.csv", "/api/v1/audit", "/api/v1/keys",
                 f"/api/v1/measurements/trend?part_id={part_id}&dimension=dA"):
        r = api.get(path)
        assert r.status_code == 200, (path, r.text)
    assert api.get("/api/v1/parts", headers=auth("wrong key")).status_code == 401
    assert loop_watch == [], f"blocking work on the event loop: {loop_watch}"


def test_no_device_endpoint_blocks_the_event_loop(api, loop_watch):
    """The simulated station: building it, the laser store's files, a capture and its record."""
    from sheetgauge.api.routers.devices import close_station

    try:
        r = api.get("/api/v1/devices", params={"probe": "false"})
        assert r.status_code == 200, r.text
        r = api.post("/api/v1/devices/laser/calibration/points", json={"height_mm": 0.0})
        assert r.status_code in (201, 422), r.text  # 422: the default scene's spot missed the gauge
        r = api.post("/api/v1/captures", json={"calibration_id": "none"})  # laser thickness: factory calibration
        assert r.status_code in (201, 202), r.text
        assert r.json()["thickness_source"] == "laser" and r.json()["capture"]["backlit_sha256"]
        r = api.post("/api/v1/captures", json={"calibration_id": "none", "thickness_mm": 2.0})
        assert r.status_code in (201, 202), r.text
        assert api.get("/api/v1/devices", params={"probe": "false"}).json()["laser_calibration"] is not None
    finally:
        close_station(api.app)
    assert loop_watch == [], f"blocking work on the event loop: {loop_watch}"
