"""Browser tests: the real server (``python -m sheetgauge run``) on a free port with a
temporary data dir, driven through Debian's Chromium by Playwright.

Screenshots of every view go to ``test-output/screenshots/``.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
SHOTS = REPO / "test-output" / "screenshots"
ADMIN_KEY = "browser-tests-admin-key-0123456789"
CHROME_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]


def pytest_collection_modifyitems(config, items):
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.browser)
            if not Path(CHROMIUM).exists():
                item.add_marker(pytest.mark.skip(reason=f"{CHROMIUM} is missing (apt-get install chromium)"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, url: str, admin_key: str, data_dir: Path | None = None):
        self.url = url
        self.admin_key = admin_key
        self.data_dir = data_dir  # the server's data folder (its SQLite database is there)

    def client(self, key: str | None = None) -> httpx.Client:
        return httpx.Client(base_url=self.url + "/api/v1", headers={"Authorization": f"Bearer {key or self.admin_key}"}, timeout=120)

    def make_key(self, name: str, role: str) -> str:
        with self.client() as c:
            r = c.post("/keys", json={"name": name, "role": role})
            r.raise_for_status()
            return r.json()["key"]


def build_frontend() -> None:
    build = subprocess.run(["bash", str(REPO / "scripts" / "build-frontend.sh")], capture_output=True, text=True)
    if build.returncode != 0:
        pytest.fail(f"frontend build failed:\n{build.stdout}\n{build.stderr}")


def start_server(data: Path, **extra_env: str):
    """``python -m sheetgauge run`` on a free port with its data in ``data``; returns
    (Server, stop). The worktree's backend is imported (PYTHONPATH made absolute)."""
    port = _free_port()
    env = {
        **os.environ,
        "SHEETGAUGE_HOST": "127.0.0.1",
        "SHEETGAUGE_PORT": str(port),
        "SHEETGAUGE_DATA_DIR": str(data),
        "SHEETGAUGE_ADMIN_KEY": ADMIN_KEY,
        "SHEETGAUGE_WORKERS": "1",
        "SHEETGAUGE_LOG_LEVEL": "warning",
        "PYTHONPATH": os.pathsep.join([str(REPO / "backend"), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]),
        **extra_env,
    }
    env.pop("SHEETGAUGE_DATABASE_URL", None)
    log = open(data / "server.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "sheetgauge", "run"], cwd=str(data), env=env, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        if proc.poll() is not None:
            log.close()
            pytest.fail(f"server exited with {proc.returncode}:\n{(data / 'server.log').read_text()[-3000:]}")
        try:
            if httpx.get(url + "/api/v1/health", timeout=2).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            proc.terminate()
            pytest.fail(f"server did not answer within 60 s:\n{(data / 'server.log').read_text()[-3000:]}")
        time.sleep(0.25)

    def stop():
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()

    return Server(url, ADMIN_KEY, data), stop


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    build_frontend()
    srv, stop = start_server(tmp_path_factory.mktemp("sg-data"))
    yield srv
    stop()


@pytest.fixture(scope="session")
def browser_context(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    profile = tmp_path_factory.mktemp("chromium-profile")
    downloads = tmp_path_factory.mktemp("downloads")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(profile), executable_path=CHROMIUM, args=CHROME_ARGS, headless=True,
            viewport={"width": 1600, "height": 1000}, accept_downloads=True, downloads_path=str(downloads),
        )
        ctx.set_default_timeout(30_000)
        yield ctx
        ctx.close()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)


@pytest.fixture
def page(browser_context, server, request, shots):
    # every test starts signed out with default display settings (the context is shared)
    browser_context.clear_cookies()
    pg = browser_context.new_page()
    pg.goto(server.url + "/api/v1/health")
    pg.evaluate("localStorage.clear(); sessionStorage.clear()")
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    # the Content-Security-Policy must not block anything the frontend does
    csp: list[str] = []
    pg.on("console", lambda m: csp.append(m.text) if "Content Security Policy" in m.text else None)
    pg.errors = errors
    yield pg
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:  # what the page showed when the test failed
        SHOTS.mkdir(parents=True, exist_ok=True)
        try:
            pg.screenshot(path=str(SHOTS / f"FAILED-{request.node.name}.png"))
        except Exception:  # noqa: BLE001 - best effort only
            pass
    pg.close()
    assert not errors, f"uncaught errors in the page: {errors}"
    assert not csp, f"blocked by the Content-Security-Policy: {csp}"


@pytest.fixture(scope="session")
def shots():
    SHOTS.mkdir(parents=True, exist_ok=True)
    for old in SHOTS.glob("FAILED-*.png"):  # from an earlier run
        old.unlink()

    def take(page, name: str, full_page: bool = False):
        page.wait_for_timeout(300)  # let the spring animation of the viewer settle
        page.screenshot(path=str(SHOTS / f"{name}.png"), full_page=full_page)

    return take


def sign_in(page, server, key: str | None = None):
    """Sign in with an API key (the set-up path; people use sign_in_person)."""
    page.goto(server.url + "/")
    page.click("[data-testid=use-key]")
    page.fill("[data-testid=api-key]", key or server.admin_key)
    page.click("[data-testid=sign-in]")
    page.wait_for_selector("[data-testid=me]")


def sign_in_person(page, server, username: str, password: str):
    page.goto(server.url + "/")
    page.fill("[data-testid=username]", username)
    page.fill("[data-testid=password]", password)
    page.click("[data-testid=sign-in]")
    page.wait_for_selector("[data-testid=me]")


def make_user(server, username: str, role: str, password: str, **extra) -> dict:
    with server.client() as c:
        r = c.post("/users", json={"username": username, "role": role, "password": password, **extra})
        if r.status_code == 409:  # made by an earlier test of this session
            return next(u for u in c.get("/users").json()["items"] if u["username"] == username)
        r.raise_for_status()
        return r.json()


SMALL_STATION = dict(image_size=(640, 480), mm_per_px=0.15)
# A circle grid that fits the small station's 96 x 72 mm field in every pose. Few dots
# keep the calibration job short (its sub-pixel dot fits cost ~0.2 s per dot here).
GRID = {"type": "circle_grid", "rows": 5, "cols": 6, "pitch_mm": 10.0, "diameter_mm": 5.0, "plate_thickness_mm": 0.0}
POSES = [
    dict(tilt_deg=25, tilt_axis_deg=0, lift_mm=10),
    dict(tilt_deg=25, tilt_axis_deg=90, rotation_deg=10, lift_mm=10),
    dict(tilt_deg=30, tilt_axis_deg=45, rotation_deg=-8, lift_mm=10),
]


@pytest.fixture(scope="session")
def sim_images(tmp_path_factory):
    """Simulated images at test size (the small station, 640 x 480 px at 0.15 mm/px):
    the small part (60 x 40 mm, a 12 mm hole), circle-grid target poses, a bad file."""
    import cv2

    from sheetgauge.sim import SimStation, small_part
    from sheetgauge.core.targets.model import TargetSpec
    from sheetgauge.sim.targets import render_target, target_pose

    d = tmp_path_factory.mktemp("sim")
    st = SimStation.small(**SMALL_STATION)
    img, truth = st.render_part(small_part(0.0), seed=3)
    out = {"truth": truth, "station": st, "part": d / "small_part.png"}
    cv2.imwrite(str(out["part"]), img)
    # the same part again, placed a little differently (a second sample for trends)
    img2, _ = st.render_part(small_part(0.0), offset_mm=(1.5, -1.0), rotation_deg=2.0, seed=4)
    out["part2"] = d / "small_part_2.png"
    cv2.imwrite(str(out["part2"]), img2)
    # a 3 mm thick part: the wall is seen inside the holes, so lower edges appear
    img3, _ = st.render_part(small_part(3.0), seed=5)
    out["thick"] = d / "small_part_3mm.png"
    cv2.imwrite(str(out["thick"]), img3)
    tgt = TargetSpec.from_dict(GRID)
    out["poses"] = []
    for i, kw in enumerate(POSES):
        im, _ = render_target(st.camera, tgt, target_pose(st.plane, tgt, **kw), seed=10 + i)
        path = d / f"grid_pose_{i}.png"
        cv2.imwrite(str(path), im)
        out["poses"].append(path)
    im, _ = render_target(st.camera, tgt, target_pose(st.plane, tgt), seed=20)
    out["plane"] = d / "grid_flat.png"
    cv2.imwrite(str(out["plane"]), im)
    out["bad"] = d / "not_an_image.png"
    out["bad"].write_bytes(b"this is a text file, not a PNG\n" * 10)
    return out


def wait_js(page, expression: str, timeout: float = 30_000, interval_ms: float = 100):
    """Wait until the JavaScript ``expression`` is truthy in the page. Like
    ``page.wait_for_function``, but evaluated through the DevTools protocol: the page's
    Content-Security-Policy forbids eval, which Playwright's string predicates use."""
    import time as _time

    deadline = _time.monotonic() + timeout / 1000
    while True:
        try:
            if page.evaluate(expression):
                return
        except Exception:  # noqa: BLE001 - the page may be navigating; try again
            pass
        if _time.monotonic() > deadline:
            raise TimeoutError(f"page condition not met within {timeout / 1000:g} s: {expression}")
        page.wait_for_timeout(interval_ms)

