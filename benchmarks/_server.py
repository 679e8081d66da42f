"""Shared by the benchmark scripts: the real server (``python -m sheetgauge run``) on a
free port with a temporary data directory, for benchmarks that time the HTTP API."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket() as so:
        so.bind(("127.0.0.1", 0))
        return so.getsockname()[1]


@contextlib.contextmanager
def live_server(start_timeout_s: float = 240.0, **env_extra: str):
    """Yield ``(base_url, admin_key)`` of a freshly started server (SQLite in a temporary
    data dir, the default workers); stopped and its data removed on exit."""
    import httpx

    port = free_port()
    key = "bench-admin-key-" + os.urandom(6).hex()
    with tempfile.TemporaryDirectory(prefix="sg-bench-") as d:
        env = dict(os.environ, SHEETGAUGE_DATA_DIR=d, SHEETGAUGE_ADMIN_KEY=key, SHEETGAUGE_PORT=str(port),
                   SHEETGAUGE_HOST="127.0.0.1", **env_extra)
        # the server's log goes to a file: an unread pipe fills (an access-log line per
        # poll) and blocks the server
        log_path = Path(d) / "server.log"
        log_f = open(log_path, "w")
        proc = subprocess.Popen([sys.executable, "-m", "sheetgauge", "run"], env=env, stdout=log_f,
                                stderr=subprocess.STDOUT, text=True)
        base = f"http://127.0.0.1:{port}/api/v1"
        try:
            t0 = time.monotonic()
            while True:
                if proc.poll() is not None:
                    raise RuntimeError(f"server exited: {log_path.read_text()[-2000:]}")
                try:
                    if httpx.get(base + "/health", timeout=1.0).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.monotonic() - t0 > start_timeout_s:  # a loaded 2-core machine: the start takes ~30 s
                    raise RuntimeError(f"server did not answer /health within {start_timeout_s:.0f} s")
                time.sleep(0.1)
            yield base, key
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
            log_f.close()
