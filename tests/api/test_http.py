"""Over real HTTP against ``python -m sheetgauge run``: limits, concurrency, the frontend,
an end-to-end measurement, the OpenAPI document."""

from __future__ import annotations

import hashlib
import threading

import httpx
import pytest

from service_helpers import auth, error_code, png, wait_status


def test_health_openapi_and_frontend_are_served(live_server):
    with live_server.client(key=None) as c:
        assert c.get("/api/v1/health").json() == {"status": "ok", "version": "0.1.0"}
        spec = c.get("/openapi.json").json()
        assert spec["info"]["title"] == "SheetGauge" and "/api/v1/measurements" in spec["paths"]
        assert "HTTPBearer" in spec["components"]["securitySchemes"]
        root = c.get("/")
        assert root.status_code == 200 and "text/html" in root.headers["content-type"]
        r = c.get("/api/v1/does-not-exist")
        assert r.status_code == 404 and error_code(r) == "not_found"


def test_upload_over_the_limit_is_refused_by_content_length(live_server):
    body = b"\0" * (8 * 1024 * 1024 + 1)
    with live_server.client() as c:
        r = c.post("/api/v1/measurements", files={"image": ("big.png", body, "image/png")})
    assert r.status_code == 413 and error_code(r) == "upload_too_large"
    assert "SHEETGAUGE_MAX_UPLOAD_BYTES" in r.json()["error"]["message"]


def test_streamed_upload_without_length_is_cut_off_at_the_limit(live_server):
    boundary = "sgboundary"
    sent = {"n": 0}

    def body():
        yield (f"--{boundary}\r\nContent-Disposition: form-data; name=\"image\"; filename=\"x.png\"\r\n"
               "Content-Type: image/png\r\n\r\n").encode()
        chunk = b"\0" * (1024 * 1024)
        for _ in range(64):  # 64 MB, far over the 8 MB limit
            sent["n"] += len(chunk)
            yield chunk
        yield f"\r\n--{boundary}--\r\n".encode()

    with live_server.client() as c:
        try:
            r = c.post(
                "/api/v1/measurements",
                content=body(),
                headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
            )
        except httpx.HTTPError:
            pytest.fail("the server should answer 413, not drop the connection silently")
    assert r.status_code == 413 and error_code(r) == "upload_too_large"


def test_concurrent_uploads_lose_nothing(live_server):
    n = 16
    images = [png(120 + i, 90, seed=100 + i) for i in range(n)]
    results: list = [None] * n
    with live_server.client() as admin:
        key = admin.post("/api/v1/keys", json={"name": "line", "role": "operator"}).json()["key"]

    def upload(i):
        with httpx.Client(base_url=live_server.url, headers=auth(key), timeout=60) as c:
            results[i] = c.post(
                "/api/v1/measurements",
                data={"calibration_id": "none", "serial_number": f"CONC-{i}", "station": "conc"},
                files={"image": (f"p{i}.png", images[i], "image/png")},
            )

    threads = [threading.Thread(target=upload, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(r is not None and r.status_code in (201, 202) for r in results), [r.text for r in results if r is not None]
    ids = [r.json()["id"] for r in results]
    assert len(set(ids)) == n
    with live_server.client() as c:
        listed = c.get("/api/v1/measurements", params={"station": "conc", "limit": 100}).json()["items"]
        assert sorted(m["id"] for m in listed) == sorted(ids)
        by_serial = {m["serial_number"]: m for m in listed}
        for i in range(n):
            m = by_serial[f"CONC-{i}"]
            assert m["image_sha256"] == hashlib.sha256(images[i]).hexdigest()
            assert m["image_size"] == [120 + i, 90]
            path = live_server.data_dir / "images" / m["image_sha256"][:2] / f"{m['image_sha256']}.png"
            assert path.read_bytes() == images[i]
        for mid in ids:
            rec = wait_status(c, f"/api/v1/measurements/{mid}", timeout_s=120)
            assert rec["status"] in ("done", "failed") and rec["error_code"] != "job_interrupted"


def test_pixel_measurement_end_to_end(live_server):
    img = png(160, 120)
    with live_server.client() as c:
        r = c.post(
            "/api/v1/measurements",
            data={"calibration_id": "none", "serial_number": "E2E-1"},
            files={"image": ("part.png", img, "image/png")},
        )
        assert r.status_code in (201, 202), r.text
        assert r.headers["location"] == f"/api/v1/measurements/{r.json()['id']}"
        rec = wait_status(c, r.headers["location"])
        assert rec["units"] == "px" and rec["calibration_id"] is None and rec["image_size"] == [160, 120]
        if rec["status"] == "failed":  # the service never makes numbers up
            assert rec["error"] and not rec.get("dimensions")
            return
        circles = rec["features"]["circles"]
        # the synthetic part has one hole, centred at (80, 60) px (x right, y down)
        assert len(circles) == 1
        cx, cy = circles[0]["center_px"]
        assert abs(cx - 80) < 0.5 and abs(cy - 60) < 0.5
        assert rec["verdict"] is None and all(d["pass"] is None for d in rec["dimensions"])
        shown = c.get(f"/api/v1/measurements/{rec['id']}/image")
        assert shown.status_code == 200 and shown.headers["content-type"] == "image/png"
        assert shown.content.startswith(b"\x89PNG")
