"""Request/reply ASCII line devices on a serial port, the part the laser module and the
displacement sensor share.

One command line out, one reply line back, every read bounded by a deadline. The port
is any pyserial URL (``/dev/ttyUSB0``, ``/dev/serial/by-id/...``, ``socket://host:port``,
``rfc2217://...``), opened with :func:`serial.serial_for_url`, so the simulators in
:mod:`sheetgauge.devices.sim_serial` exercise exactly this code.

Reconnection: any I/O error (the cable pulled, the USB adapter re-enumerated) closes the
port; the next command reopens it. A command that failed on I/O is retried once on a
fresh port, because every command of both protocols is idempotent (``ON`` twice is on).
A timeout is *not* retried: the device may be slow, and doubling a bounded wait is
worse than saying clearly that it did not answer.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import serial

try:  # termios.error is not an OSError; pyserial lets it escape from tcflush on a dead pty
    from termios import error as _TermiosError
except ImportError:  # pragma: no cover - not POSIX
    class _TermiosError(Exception):
        pass

from .errors import DeviceError

__all__ = ["LineDevice", "DeviceState"]

MAX_LINE_BYTES = 256
_POLL_S = 0.02


@dataclass(frozen=True)
class DeviceState:
    """What ``GET /devices`` reports for one device."""

    name: str
    kind: str
    backend: str
    url: str
    state: str  # "connected" | "disconnected" | "error" | "busy"
    last_error: dict | None
    last_ok_at: float | None
    info: dict

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "kind": self.kind,
            "backend": self.backend,
            "url": self.url,
            "state": self.state,
            "last_error": self.last_error,
            "last_ok_at": self.last_ok_at,
            "info": self.info,
        }


class LineDevice:
    """A line-protocol device behind a pyserial URL.

    Subclasses set ``name``, ``code_prefix`` (error codes are ``<prefix>_no_answer``…),
    ``eol`` and implement :meth:`_check_reply`.

    Parameters
    ----------
    url : pyserial port name or URL.
    baudrate : line speed (ignored by ``socket://``).
    timeout_s : the bound on waiting for one reply line.
    lock_timeout_s : the bound on waiting for another thread's exchange to finish.
    """

    name = "device"
    kind = "serial"
    code_prefix = "device"
    eol = b"\n"

    def __init__(self, url: str, *, baudrate: int = 115200, timeout_s: float = 1.0, lock_timeout_s: float = 5.0):
        if not url:
            raise ValueError(f"{self.name}: no serial port configured")
        self.url = url
        self.baudrate = int(baudrate)
        self.timeout_s = float(timeout_s)
        self.lock_timeout_s = float(lock_timeout_s)
        self._port: serial.SerialBase | None = None
        self._lock = threading.Lock()
        self.last_error: DeviceError | None = None
        self.last_ok_at: float | None = None
        self.reconnects = 0
        self._io_failure: str | None = None
        self.info: dict = {}

    # -- errors -------------------------------------------------------------------
    def _error(self, action: str, detail: str, what: str, status: int) -> DeviceError:
        err = DeviceError(self.name, action, detail, code=f"{self.code_prefix}_{what}", http_status=status)
        self.last_error = err
        return err

    # -- port ---------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._port is not None and self._port.is_open

    def _open(self, action: str) -> serial.SerialBase:
        if self.connected:
            return self._port  # type: ignore[return-value]
        try:
            port = serial.serial_for_url(
                self.url, baudrate=self.baudrate, bytesize=8, parity="N", stopbits=1,
                timeout=_POLL_S, write_timeout=self.timeout_s, do_not_open=True,
            )
            port.open()
        except (serial.SerialException, OSError, ValueError, _TermiosError) as exc:
            after = f" (after the open port failed: {self._io_failure})" if self._io_failure else ""
            raise self._error(
                action, f"cannot open serial port {self.url!r}: {exc}{after}; is the device plugged in?",
                "port_missing", 503,
            ) from exc
        self._io_failure = None
        self._port = port
        return port

    def _drop(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except Exception:  # closing a vanished port may itself fail; it is gone either way
                pass

    def close(self) -> None:
        with self._lock:
            self._drop()

    # -- one exchange -------------------------------------------------------------
    def _read_line(self, port: serial.SerialBase, action: str) -> bytes:
        deadline = time.monotonic() + self.timeout_s
        buf = bytearray()
        while True:
            chunk = port.read(max(1, min(port.in_waiting, MAX_LINE_BYTES)))
            if chunk:
                buf += chunk
                end = buf.find(self.eol)
                if 0 <= end <= MAX_LINE_BYTES:
                    return bytes(buf[:end]).rstrip(b"\r")
                if len(buf) > MAX_LINE_BYTES:
                    raise self._error(
                        action, f"reply longer than {MAX_LINE_BYTES} bytes without a line end: {bytes(buf[:40])!r}...",
                        "bad_reply", 502,
                    )
            if time.monotonic() >= deadline:
                if buf:
                    raise self._error(
                        action, f"incomplete reply within {self.timeout_s:g} s (no line end): {bytes(buf[:60])!r}",
                        "bad_reply", 502,
                    )
                raise self._error(action, f"no answer within {self.timeout_s:g} s on {self.url}", "no_answer", 504)

    def _exchange_once(self, command: str, action: str) -> bytes:
        port = self._open(action)
        port.reset_input_buffer()  # a late answer to an earlier, timed-out command
        port.write(command.encode("ascii") + self.eol)
        port.flush()
        return self._read_line(port, action)

    def transact(self, command: str, action: str | None = None):
        """Send one command, return the checked reply (see :meth:`_check_reply`)."""
        action = action or command.split(" ")[0].lower()
        if not self._lock.acquire(timeout=self.lock_timeout_s):
            raise self._error(action, f"another exchange held the port for more than {self.lock_timeout_s:g} s", "busy", 503)
        try:
            for attempt in range(2):
                try:
                    raw = self._exchange_once(command, action)
                    break
                except (serial.SerialException, OSError, _TermiosError) as exc:
                    self._drop()
                    self._io_failure = str(exc) or type(exc).__name__
                    if attempt == 0:
                        self.reconnects += 1
                        time.sleep(0.05)
                        continue
                    raise self._error(
                        action, f"serial port {self.url} failed during the exchange ({exc}); the cable may be unplugged",
                        "disconnected", 503,
                    ) from exc
                except DeviceError:
                    raise
            try:
                text = raw.decode("ascii")
                if any(ord(c) < 32 and c != "\t" for c in text):
                    raise UnicodeDecodeError("ascii", raw, 0, len(raw), "control character")
            except UnicodeDecodeError:
                raise self._error(action, f"garbled reply {raw[:60]!r} (not protocol ASCII)", "bad_reply", 502) from None
            result = self._check_reply(command, text, action)
            self.last_error = None
            self.last_ok_at = time.time()
            return result
        finally:
            self._lock.release()

    def _check_reply(self, command: str, text: str, action: str):  # pragma: no cover - abstract
        raise NotImplementedError

    # -- status -------------------------------------------------------------------
    def state(self, backend: str = "serial") -> DeviceState:
        if self._lock.locked():
            st = "busy"
        elif self.last_error is not None:
            st = "error"
        elif self.connected:
            st = "connected"
        else:
            st = "disconnected"
        return DeviceState(
            name=self.name, kind=self.kind, backend=backend, url=self.url, state=st,
            last_error=self.last_error.to_dict() if self.last_error else None,
            last_ok_at=self.last_ok_at, info=dict(self.info),
        )
