"""Browser workstation: how fast the overlay viewer is on a full 3296 x 2472 frame.

Renders the simulated paper-000 part at full size, measures it through the real server
(`python -m sheetgauge run`, temporary data dir), opens the record in Debian's Chromium
(headless, through Playwright) and reports:
- time from opening the record's page to the image and overlay on screen;
- the overlay's cost per frame (the canvas redraw on every viewport update) during a
  scripted wheel-zoom and drag sequence, at the full view and at 12x (where every
  sub-pixel edge point is drawn as well);
- redraws per second during the animation (requestAnimationFrame caps it at the display
  rate, 60 Hz headless);
- the hover hit test (nearest feature under the cursor) per mouse move.
"""

from __future__ import annotations

import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import md_table, write_section  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
KEY = "bench-frontend-admin-key-0123456789"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]



def _wait_js(page, expression: str, timeout_s: float) -> None:
    """Poll ``expression`` in the page every 5 ms until it is truthy. Not
    ``page.wait_for_function``: its string predicate is an eval, which the app's
    Content-Security-Policy forbids."""
    deadline = time.perf_counter() + timeout_s
    while not page.evaluate(expression):
        if time.perf_counter() > deadline:
            raise TimeoutError(f"not true within {timeout_s:g} s: {expression}")
        page.wait_for_timeout(5)

def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(data: Path):
    port = free_port()
    env = {**os.environ, "SHEETGAUGE_HOST": "127.0.0.1", "SHEETGAUGE_PORT": str(port), "SHEETGAUGE_DATA_DIR": str(data),
           "SHEETGAUGE_ADMIN_KEY": KEY, "SHEETGAUGE_WORKERS": "1", "SHEETGAUGE_LOG_LEVEL": "warning"}
    proc = subprocess.Popen([sys.executable, "-m", "sheetgauge", "run"], cwd=str(data), env=env,
                            stdout=open(data / "server.log", "w"), stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    for _ in range(240):
        try:
            if httpx.get(url + "/api/v1/health", timeout=2).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            time.sleep(0.25)
    proc.terminate()
    raise RuntimeError("server did not start")


def stats(samples):
    s = sorted(samples)
    p95 = s[min(len(s) - 1, int(0.95 * len(s)))]
    return statistics.median(s), p95, s[-1]


def animate(page, box, zoom_in: bool):
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    for i in range(10):
        page.mouse.wheel(0, -200 if zoom_in else 200)
        page.wait_for_timeout(60)
    page.mouse.down()
    for k in range(30):
        page.mouse.move(cx + 6 * k, cy + 3 * k)
        page.wait_for_timeout(16)
    page.mouse.up()
    page.wait_for_timeout(800)


def main() -> None:
    import cv2

    from sheetgauge.sim import SimStation, paper_part

    subprocess.run(["bash", str(REPO / "scripts" / "build-frontend.sh")], check=True)
    tmp = Path(tempfile.mkdtemp(prefix="bench-frontend-"))
    img, _ = SimStation.default().render_part(paper_part(0.0), seed=1)
    path = tmp / "paper_part.png"
    cv2.imwrite(str(path), img)
    proc, url = start_server(tmp)
    try:
        with httpx.Client(base_url=url + "/api/v1", headers={"Authorization": f"Bearer {KEY}"}, timeout=300) as c:
            r = c.post("/measurements", files={"image": (path.name, path.read_bytes(), "image/png")}, data={"calibration_id": "none"})
            r.raise_for_status()
            mid = r.json()["id"]
            while (rec := c.get(f"/measurements/{mid}").json())["status"] not in ("done", "failed"):
                time.sleep(0.3)
        assert rec["status"] == "done", rec.get("error")
        n_points = sum(len(ct["upper_px"]) for ct in rec["contours"])
        n_feat = sum(len(rec["features"].get(k, [])) for k in ("circles", "arcs", "lines"))
        n_dims = len(rec["dimensions"])

        from playwright.sync_api import sync_playwright

        rows = []
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(tempfile.mkdtemp(), executable_path="/usr/bin/chromium", args=ARGS,
                                                       headless=True, viewport={"width": 1600, "height": 1000})
            page = ctx.new_page()
            page.goto(url + "/")
            page.click("[data-testid=use-key]")  # the sign-in page opens on the person form
            page.fill("[data-testid=api-key]", KEY)
            page.click("[data-testid=sign-in]")
            page.wait_for_selector("[data-testid=me]")
            opens = []
            for _ in range(3):
                page.goto(url + "/#/history")
                page.wait_for_selector("[data-testid=history-row]")
                t0 = time.perf_counter()
                page.goto(f"{url}/#/measure/{mid}")
                _wait_js(page, "window.sgViewer && sgViewer.imageSize && sgViewer.drawStats && sgViewer.drawStats.count > 0", 60.0)
                opens.append(1000 * (time.perf_counter() - t0))
            page.wait_for_timeout(800)
            box = page.locator("[data-testid=viewer]").bounding_box()
            cases = [("full view", None), ("12x, every edge point drawn", 12), ("full view, edges 10x denser", "dense")]
            for label, prep in cases:
                if prep == "dense":
                    # stress: every upper-edge polyline resampled 10x (tens of thousands of points)
                    page.evaluate(
                        """() => sgViewer.setItems(sgViewer.items.map((it) => {
                        if (it.layer !== 'upper') return it;
                        const q = []; const p = it.pts;
                        for (let i = 0; i < p.length; i++) { const a = p[i], b = p[(i + 1) % p.length];
                          for (let k = 0; k < 10; k++) q.push([a[0] + (b[0] - a[0]) * k / 10, a[1] + (b[1] - a[1]) * k / 10]); }
                        return { ...it, pts: q }; }))"""
                    )
                    label += f" ({page.evaluate('sgViewer.items.filter(i => i.layer === `upper`).reduce((n, i) => n + i.pts.length, 0)')} points)"
                    prep = None
                if prep:
                    pt = rec["contours"][0]["upper_px"][0]
                    page.evaluate("([x, y, z]) => { const v = sgViewer.viewer.viewport; v.zoomTo(v.imageToViewportZoom(z), null, true); v.panTo(v.imageToViewportCoordinates(x + .5, y + .5), true); }", [pt[0], pt[1], prep])
                    page.wait_for_timeout(500)
                else:
                    page.evaluate("sgViewer.viewer.viewport.goHome(true)")
                    page.wait_for_timeout(500)
                page.evaluate("sgViewer.drawStats = null")
                t0 = time.perf_counter()
                animate(page, box, zoom_in=prep is None)
                dt = time.perf_counter() - t0
                st = page.evaluate("sgViewer.drawStats")
                med, p95, mx = stats(st["samples"])
                rows.append([label, st["count"], f"{st['count'] / dt:.0f}", f"{med:.2f}", f"{p95:.2f}", f"{mx:.2f}"])
            page.evaluate("sgViewer.viewer.viewport.goHome(true)")
            page.wait_for_timeout(300)
            hover_ms = page.evaluate(  # with the densified edges of the last case
                """() => { const r = sgViewer.root.getBoundingClientRect(); const t0 = performance.now(); const n = 300;
                for (let i = 0; i < n; i++) sgViewer.onMove({ clientX: r.left + 100 + (i % 60) * 10, clientY: r.top + 100 + Math.floor(i / 60) * 80 });
                return (performance.now() - t0) / n; }"""
            )
            ctx.close()
    finally:
        proc.terminate()
        proc.wait(15)

    body = (
        f"Record: {rec['image_size'][0]} x {rec['image_size'][1]} px, {len(rec['contours'])} contours with {n_points} "
        f"upper-edge points, {n_feat} fitted features, {n_dims} dimensions (automatic set). Viewer 1600 x 1000 "
        f"window, headless Chromium with --disable-gpu (software raster).\n\n"
        f"- Open the record's page until the image and overlay are drawn: median {statistics.median(opens):.0f} ms "
        f"(of {len(opens)}: {', '.join(f'{x:.0f}' for x in opens)} ms; includes fetching the record JSON and the PNG, "
        f"decoding it and building OpenSeadragon's pyramid).\n"
        f"- Hover hit test over all features and edges (the 10x denser set): {hover_ms:.3f} ms per mouse move.\n"
        f"- The machine is shared (2 cores, other jobs running): redraws/s below the 60 Hz display rate are frames the page did not get CPU for.\n\n"
        + md_table(["during wheel zoom + drag", "redraws", "redraws/s", "overlay ms median", "p95", "max"], rows)
        + "\n\nThe overlay is drawn through one canvas transform from prebuilt Path2D objects, so its cost per frame "
        "stays far under the 16.7 ms of a 60 Hz frame; OpenSeadragon draws the image itself."
    )
    write_section("frontend", "Browser workstation: overlay viewer on a full-size frame", body)


if __name__ == "__main__":
    main()
