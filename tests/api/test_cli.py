"""The command line: ``run`` prints the URL and an admin key (kept across restarts),
``migrate``, ``create-key``, ``create-user``, ``rotate-admin-key``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

import httpx

from service_helpers import auth


def sheetgauge(*args, env):
    return subprocess.run([sys.executable, "-m", "sheetgauge", *args], env={**os.environ, **env},
                          capture_output=True, text=True, timeout=120)


def test_migrate_then_create_key_gives_a_working_key(tmp_path):
    env = {"SHEETGAUGE_DATA_DIR": str(tmp_path / "data")}
    env.pop("SHEETGAUGE_ADMIN_KEY", None)
    first = sheetgauge("migrate", env=env)
    assert first.returncode == 0, first.stderr
    from sheetgauge.store.migrate import head_revision

    head = head_revision()  # the newest migration, whichever branch added it
    assert f"migrated empty -> {head}" in first.stdout
    again = sheetgauge("migrate", env=env)
    assert f"schema up to date (revision {head})" in again.stdout
    made = sheetgauge("create-key", "--name", "mes-line-2", "--role", "mes", env=env)
    assert made.returncode == 0, made.stderr
    key = made.stdout.strip().splitlines()[-1]
    assert key.startswith("sg_")
    bad = sheetgauge("create-key", "--name", "x", "--role", "root", env=env)
    assert bad.returncode != 0 and "invalid choice" in bad.stderr
    # the app on the same data folder (in-process: that `run` serves the command line's
    # database is the next test's, which rotates the key with the command line)
    from fastapi.testclient import TestClient

    from sheetgauge.api.app import create_app
    from sheetgauge.settings import Settings

    with TestClient(create_app(Settings(data_dir=tmp_path / "data", workers=0), run_jobs=False)) as client:
        r = client.get("/api/v1/me", headers=auth(key))
    assert r.json() == {"name": "mes-line-2", "role": "mes"}


def _startup_key(server, timeout_s=30) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = re.search(r"admin API key: (sg_\S+)", server.log())
        if m:
            return m.group(1)
        time.sleep(0.1)
    raise AssertionError(server.log())


def test_run_prints_url_and_keeps_the_admin_key_until_rotated(live_server_factory):
    server = live_server_factory(SHEETGAUGE_ADMIN_KEY="")
    log = server.log()
    assert f"SheetGauge is at http://127.0.0.1:{server.port}/" in log
    assert "camera: sim, laser: sim" in log
    assert "python -m sheetgauge create-user" in log  # no people yet: says how to make the first
    key1 = _startup_key(server)
    assert httpx.get(server.url + "/api/v1/me", headers=auth(key1)).json()["role"] == "admin"
    lasting = httpx.post(server.url + "/api/v1/keys", json={"name": "kept", "role": "qa"}, headers=auth(key1)).json()["key"]
    server.stop()
    server.log_path.write_text("")
    # a restart keeps the key: the log names its prefix and how to rotate it, never the key
    server2 = live_server_factory(SHEETGAUGE_ADMIN_KEY="")
    time.sleep(0.2)
    log2 = server2.log()
    assert key1 not in log2 and f"begins with {key1[:8]}" in log2 and "rotate-admin-key" in log2
    assert httpx.get(server2.url + "/api/v1/me", headers=auth(key1)).status_code == 200
    server2.stop()
    # rotating on purpose: a new key, the old one stops working, other keys stay
    env = {"SHEETGAUGE_DATA_DIR": server2.env["SHEETGAUGE_DATA_DIR"], "SHEETGAUGE_ADMIN_KEY": ""}
    rot = sheetgauge("rotate-admin-key", env=env)
    assert rot.returncode == 0, rot.stderr
    key2 = rot.stdout.strip().splitlines()[-1]
    assert key2.startswith("sg_") and key2 != key1
    made = subprocess.run([sys.executable, "-m", "sheetgauge", "create-user", "--username", "anna", "--name", "Anna K",
                           "--role", "admin", "--password-stdin"], input="correct horse battery\n",
                          env={**os.environ, **env}, capture_output=True, text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    short = subprocess.run([sys.executable, "-m", "sheetgauge", "create-user", "--username", "bob", "--role", "qa",
                            "--password-stdin"], input="short\n", env={**os.environ, **env}, capture_output=True, text=True,
                           timeout=120)
    assert short.returncode != 0 and "at least 8 characters" in short.stderr
    server3 = live_server_factory(SHEETGAUGE_ADMIN_KEY="")
    assert httpx.get(server3.url + "/api/v1/me", headers=auth(key1)).status_code == 401
    assert httpx.get(server3.url + "/api/v1/me", headers=auth(key2)).status_code == 200
    assert httpx.get(server3.url + "/api/v1/me", headers=auth(lasting)).json() == {"name": "kept", "role": "qa"}
    with httpx.Client(base_url=server3.url) as c:
        r = c.post("/api/v1/session", json={"username": "anna", "password": "correct horse battery"})
        assert r.status_code == 200, r.text
        assert c.get("/api/v1/session").json()["name"] == "Anna K"
    assert "schema up to date" in server3.log()
    assert "no user accounts yet" not in server3.log()


def test_invalid_settings_stop_with_a_clear_message(tmp_path):
    r = sheetgauge("run", env={"SHEETGAUGE_DATA_DIR": str(tmp_path), "SHEETGAUGE_PORT": "99999"})
    assert r.returncode != 0 and "SHEETGAUGE_PORT" in r.stderr
    r = sheetgauge("run", env={"SHEETGAUGE_DATA_DIR": str(tmp_path), "SHEETGAUGE_ADMIN_KEY": "short"})
    assert r.returncode != 0 and "SHEETGAUGE_ADMIN_KEY" in r.stderr
