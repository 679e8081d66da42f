"""Simulated serial devices: the laser module (SGL/1) and the displacement sensor
(SGD/1), each a thread serving its protocol on a pseudo-terminal or a TCP socket.

The drivers talk to them through pyserial exactly as to the hardware:

* ``transport="pty"``: :func:`os.openpty`; the slave side is published under a stable
  symlink (``<link_dir>/<name>``, as udev's ``/dev/serial/by-id/...``), so the driver
  opens a path with pyserial's POSIX backend (termios, select, the lot).
* ``transport="socket"``: a TCP listener on 127.0.0.1; the driver opens
  ``socket://127.0.0.1:<port>``.

They misbehave on request (``fault``):

* ``"none"``: the protocol, answered at once;
* ``"no_answer"``: commands are read and ignored;
* ``"garbage"``: each command is answered with random bytes (ending with the line end,
  so a driver sees a complete but unreadable line);
* ``"slow"``: answers come ``slow_s`` seconds late;
* :meth:`unplug` / :meth:`replug`: the cable pulled and put back. Unplugging closes the
  pty (the driver's reads and writes fail with EIO, as with a vanished USB adapter) and
  removes the symlink (opening fails: the port is not there); replugging makes a new pty
  behind the same symlink. For sockets, the listener and connection close and reopen on
  the same port.
"""

from __future__ import annotations

import os
import random
import select
import socket
import tempfile
import threading
import time
import tty
from pathlib import Path

from .laser import checksum, frame, parse_frame

__all__ = ["SimulatedLineDevice", "SimulatedLaser", "SimulatedDisplacementSensor", "FAULTS"]

FAULTS = ("none", "no_answer", "garbage", "slow")


class SimulatedLineDevice:
    """Base: a line protocol served on a pty or a socket by a background thread."""

    eol = b"\n"
    name = "device"

    def __init__(self, *, transport: str = "pty", link_dir: str | os.PathLike | None = None,
                 seed: int = 0):
        if transport not in ("pty", "socket"):
            raise ValueError(f"transport must be 'pty' or 'socket', got {transport!r}")
        self.transport = transport
        self._own_dir = None
        if transport == "pty":
            if link_dir is None:
                self._own_dir = tempfile.TemporaryDirectory(prefix="sheetgauge-sim-")
                link_dir = self._own_dir.name
            self.link_path = Path(link_dir) / self.name
        self.fault = "none"
        self.slow_s = 2.0
        self.commands: list[str] = []  # every command line received, for tests
        self._rng = random.Random(seed)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._plugged = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        self._master: int | None = None
        self._slave: int | None = None
        self._listener: socket.socket | None = None
        self._conn: socket.socket | None = None
        self._port: int | None = None
        self._thread: threading.Thread | None = None

    # -- lifecycle ----------------------------------------------------------------
    @property
    def url(self) -> str:
        if self.transport == "pty":
            return str(self.link_path)
        return f"socket://127.0.0.1:{self._port}"

    def start(self) -> "SimulatedLineDevice":
        self.replug()
        self._thread = threading.Thread(target=self._serve, name=f"sim-{self.name}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and release everything (idempotent: a descriptor closed twice
        could be another device's by then)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.unplug()
        with self._lock:
            fds, self._wake_r, self._wake_w = (self._wake_r, self._wake_w), None, None
        for fd in fds:
            try:
                os.close(fd)
            except OSError:
                pass
        if self._own_dir is not None:
            self._own_dir.cleanup()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _wake(self) -> None:
        fd = self._wake_w
        if fd is None:
            return
        try:
            os.write(fd, b"x")
        except OSError:
            pass

    @property
    def plugged(self) -> bool:
        return self._plugged.is_set()

    def unplug(self) -> None:
        """Pull the cable: the port's file goes away mid-conversation."""
        with self._lock:
            self._plugged.clear()
            if self.transport == "pty":
                try:
                    os.unlink(self.link_path)
                except FileNotFoundError:
                    pass
                for fd in (self._master, self._slave):
                    if fd is not None:
                        try:
                            os.close(fd)
                        except OSError:
                            pass
                self._master = self._slave = None
            else:
                for s in (self._conn, self._listener):
                    if s is not None:
                        try:
                            s.close()
                        except OSError:
                            pass
                self._conn = self._listener = None
            self._on_unplug()
        self._wake()

    def replug(self) -> None:
        """Put the cable back: a fresh port behind the same name."""
        with self._lock:
            if self._plugged.is_set():
                return
            if self.transport == "pty":
                master, slave = os.openpty()
                # raw at once: with the default line discipline our own replies would be
                # echoed back to us before the driver opens (and sets raw mode) itself
                tty.setraw(slave)
                self._master, self._slave = master, slave
                tmp = self.link_path.with_name(self.link_path.name + ".tmp")
                try:
                    os.unlink(tmp)
                except FileNotFoundError:
                    pass
                os.symlink(os.ttyname(slave), tmp)
                os.replace(tmp, self.link_path)
            else:
                ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                ls.bind(("127.0.0.1", self._port or 0))
                ls.listen(1)
                ls.setblocking(False)
                self._port = ls.getsockname()[1]
                self._listener = ls
            self._plugged.set()
        self._wake()

    # -- the serving thread -------------------------------------------------------
    def _serve(self) -> None:
        buf = bytearray()
        while not self._stop.is_set():
            with self._lock:
                if self._wake_r is None:
                    return
                rfds = [self._wake_r]
                src = None
                if self.transport == "pty" and self._master is not None:
                    src = self._master
                elif self.transport == "socket":
                    src = self._conn if self._conn is not None else self._listener
                if src is not None:
                    rfds.append(src)
            try:
                ready, _, _ = select.select(rfds, [], [], 0.2)
            except (OSError, ValueError):
                continue  # a descriptor was closed by unplug() under us
            if rfds[0] in ready:
                try:
                    os.read(rfds[0], 64)
                except OSError:
                    pass
            if src is None or src not in ready:
                continue
            with self._lock:
                if not self._plugged.is_set() or src not in (self._master, self._conn, self._listener):
                    continue  # unplugged (and maybe replugged) while we waited
                try:
                    if self.transport == "socket" and src is self._listener:
                        conn, _ = self._listener.accept()
                        conn.setblocking(True)
                        if self._conn is not None:
                            self._conn.close()
                        self._conn = conn
                        buf.clear()
                        continue
                    data = os.read(src, 4096) if self.transport == "pty" else src.recv(4096)
                except (OSError, AttributeError):
                    data = b""
                if not data and self.transport == "socket":
                    self._conn.close()
                    self._conn = None
                    buf.clear()
                    continue
            buf += data
            while True:
                end = buf.find(self.eol)
                if end < 0:
                    break
                line, buf = bytes(buf[:end]).rstrip(b"\r\n"), buf[end + 1 :]
                self._answer(src, line)

    def _send(self, dst, data: bytes) -> None:
        with self._lock:
            if not self._plugged.is_set():
                return
            try:
                if self.transport == "pty":
                    if dst == self._master:
                        os.write(dst, data)
                elif dst is self._conn:
                    dst.sendall(data)
            except OSError:
                pass

    def _answer(self, dst, line: bytes) -> None:
        try:
            text = line.decode("ascii").strip()
        except UnicodeDecodeError:
            text = None
        if text == "":
            return
        self.commands.append(text if text is not None else repr(line))
        fault = self.fault
        if fault == "no_answer":
            return
        if fault == "garbage":
            junk = bytes(self._rng.randrange(256) for _ in range(self._rng.randrange(8, 40)))
            self._send(dst, junk.replace(self.eol, b"") + self.eol)
            return
        reply = self.handle(text) if text is not None else self.handle_undecodable(line)
        if reply is None:
            return
        if fault == "slow":
            # a late answer, sent from another thread so the port keeps reading
            t = threading.Timer(self.slow_s, self._send, args=(dst, reply.encode("ascii") + self.eol))
            t.daemon = True
            t.start()
            return
        self._send(dst, reply.encode("ascii") + self.eol)

    # -- to override --------------------------------------------------------------
    def handle(self, text: str) -> str | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def handle_undecodable(self, line: bytes) -> str | None:
        return None

    def _on_unplug(self) -> None:
        pass


class SimulatedLaser(SimulatedLineDevice):
    """An SGL/1 laser module: emits when switched on, until OFF, its watchdog, or a
    power loss (unplugging the cable powers it down, as a USB-powered module)."""

    name = "laser"

    def __init__(self, *, serial_number: str = "SIM0001", **kw):
        super().__init__(**kw)
        self.serial_number = serial_number
        self.interlock_closed = True
        self.temp_c = 31.5
        self._on_until: float | None = None

    @property
    def emitting(self) -> bool:
        """Whether the beam is on right now (what the simulated camera sees)."""
        with self._lock:
            return self._on_until is not None and time.monotonic() < self._on_until and self.plugged

    def _on_unplug(self) -> None:
        self._on_until = None

    def handle(self, text: str) -> str | None:
        body, ok = parse_frame(text)
        tokens = body.split()
        cmd = tokens[0].upper() if tokens else ""
        name = cmd.rstrip("?")
        if ok is False:
            return frame(f"ERR {name} bad_checksum checksum {checksum(body)} expected")
        if len(body) > 128:
            return frame(f"ERR {name} line_too_long at most 128 bytes")
        with self._lock:
            if cmd == "IDN?":
                return frame(f"OK IDN vendor=SheetGauge model=SGL-45-sim serial={self.serial_number} fw=1.0.0")
            if cmd == "ON":
                ttl = 10.0
                if len(tokens) > 1:
                    try:
                        ttl = float(tokens[1])
                    except ValueError:
                        return frame(f"ERR ON bad_argument ttl_s must be a number, got {tokens[1]}")
                    if not 0 < ttl <= 60:
                        return frame("ERR ON bad_argument ttl_s must be in (0, 60]")
                if not self.interlock_closed:
                    return frame("ERR ON interlock_open close the enclosure interlock")
                if self.temp_c > 60.0:
                    return frame(f"ERR ON over_temperature diode at {self.temp_c:.1f} C")
                self._on_until = time.monotonic() + ttl
                return frame(f"OK ON state=on ttl_s={ttl:g}")
            if cmd == "OFF":
                self._on_until = None
                return frame("OK OFF state=off")
            if cmd == "STATUS?":
                on = self.emitting
                left = max(0.0, self._on_until - time.monotonic()) if on else 0.0
                return frame(
                    f"OK STATUS state={'on' if on else 'off'} "
                    f"interlock={'closed' if self.interlock_closed else 'open'} "
                    f"temp_c={self.temp_c:.1f} ttl_left_s={left:.1f}"
                )
        return frame(f"ERR {name or '?'} unknown_command {body[:40]}")


class SimulatedDisplacementSensor(SimulatedLineDevice):
    """An SGD/1 sensor looking down at the measurement plane from ``reference_mm``.

    ``height_mm`` is the height of whatever lies under it (the simulated part's
    thickness, or ``None`` for nothing but the backlight); readings carry Gaussian
    noise of ``noise_mm``, reduced by averaging.
    """

    name = "displacement"
    eol = b"\r"

    def __init__(self, *, reference_mm: float = 50.0, range_mm=(20.0, 70.0), noise_mm: float = 0.002,
                 height_mm: float | None = 0.0, serial_number: str = "SIM0002", **kw):
        super().__init__(**kw)
        self.reference_mm = float(reference_mm)
        self.range_mm = (float(range_mm[0]), float(range_mm[1]))
        self.noise_mm = float(noise_mm)
        self.height_mm = height_mm
        self.serial_number = serial_number

    def handle(self, text: str) -> str | None:
        parts = text.split(",")
        cmd = parts[0]
        if cmd == "ID" and len(parts) == 1:
            lo, hi = self.range_mm
            return f"ID,SheetGauge,SGD-50-sim,{self.serial_number},{lo:.1f},{hi:.1f}"
        if cmd == "M" and len(parts) <= 2:
            n = 1
            if len(parts) == 2:
                if not parts[1].isdigit() or not 1 <= int(parts[1]) <= 64:
                    return "ER,M,02"
                n = int(parts[1])
            if self.height_mm is None:
                return "M,OVER"
            d = self.reference_mm - float(self.height_mm) + self._rng.gauss(0.0, self.noise_mm / n**0.5)
            if d > self.range_mm[1]:
                return "M,OVER"
            if d < self.range_mm[0]:
                return "M,UNDER"
            return f"M,{d:+010.4f}"
        return f"ER,{cmd[:8]},01"
