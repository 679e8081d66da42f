"""The point-laser module on a serial line: protocol SGL/1 (``docs/protocols/laser.md``).

Commands (one ASCII line each, LF-terminated, optional ``*HH`` checksum)::

    IDN?          -> OK IDN vendor=... model=... serial=... fw=...
    ON [ttl_s]    -> OK ON state=on ttl_s=<s>       (the module turns itself off after ttl_s)
    OFF           -> OK OFF state=off
    STATUS?       -> OK STATUS state=on|off interlock=closed|open temp_c=<t> ttl_left_s=<s>

Every reply ends with ``*HH``, the XOR of all bytes before the ``*`` in two upper-case
hex digits (NMEA's checksum). Errors are ``ERR <CMD> <code> <message> *HH``.
"""

from __future__ import annotations

from .errors import DeviceError
from .lineproto import LineDevice

__all__ = ["LaserModule", "checksum", "frame", "parse_frame", "PROTOCOL"]

PROTOCOL = "SGL/1"


def checksum(body: str) -> str:
    """XOR of the bytes of ``body``, two upper-case hex digits."""
    x = 0
    for b in body.encode("ascii"):
        x ^= b
    return f"{x:02X}"


def frame(body: str) -> str:
    """``body`` with its checksum appended, as both sides send it (without the LF)."""
    return f"{body} *{checksum(body)}"


def parse_frame(text: str) -> tuple[str, bool | None]:
    """Split ``"<body> *HH"`` -> (body, checksum ok); (text, None) when there is none."""
    star = text.rfind(" *")
    if star >= 0 and len(text) - star == 4:
        body, given = text[:star], text[star + 2 :]
        return body, given.upper() == checksum(body)
    return text, None


def parse_fields(tokens: list[str]) -> dict[str, str]:
    out = {}
    for tok in tokens:
        if "=" not in tok:
            raise ValueError(tok)
        k, v = tok.split("=", 1)
        out[k] = v
    return out


class LaserModule(LineDevice):
    """Client of an SGL/1 laser module.

    Every method performs one bounded exchange and raises :class:`DeviceError` with a
    ``laser_*`` code on failure (see :mod:`sheetgauge.devices.errors`).
    """

    name = "laser"
    kind = "point_laser"
    code_prefix = "laser"
    eol = b"\n"

    def __init__(self, url: str, *, ttl_s: float = 10.0, **kw):
        super().__init__(url, **kw)
        self.ttl_s = float(ttl_s)
        self.is_on: bool | None = None

    def _check_reply(self, command: str, text: str, action: str) -> dict[str, str]:
        cmd = command.split(" ")[0].rstrip("?").upper()
        body, ok = parse_frame(text)
        if ok is None:
            raise self._error(action, f"reply without checksum: {text[:80]!r}", "bad_reply", 502)
        if not ok:
            raise self._error(action, f"reply with a wrong checksum (line noise?): {text[:80]!r}", "bad_reply", 502)
        tokens = body.split(" ")
        if len(tokens) >= 3 and tokens[0] == "ERR" and tokens[1] == cmd:
            code, message = tokens[2], " ".join(tokens[3:])
            raise self._error(action, f"the laser refused: {code}: {message}", "refused", 502)
        if len(tokens) < 2 or tokens[0] != "OK" or tokens[1] != cmd:
            raise self._error(action, f"unexpected reply to {cmd}: {text[:80]!r}", "bad_reply", 502)
        try:
            return parse_fields(tokens[2:])
        except ValueError:
            raise self._error(action, f"malformed fields in reply {text[:80]!r}", "bad_reply", 502) from None

    def _cmd(self, command: str, action: str) -> dict[str, str]:
        return self.transact(frame(command), action)

    # -- the protocol -------------------------------------------------------------
    def identify(self) -> dict[str, str]:
        info = self._cmd("IDN?", "identify")
        self.info = {"protocol": PROTOCOL, **info}
        return info

    def on(self, ttl_s: float | None = None) -> dict[str, str]:
        ttl = self.ttl_s if ttl_s is None else float(ttl_s)
        reply = self._cmd(f"ON {ttl:g}", "on")
        if reply.get("state") != "on":
            raise self._error("on", f"the laser answered state={reply.get('state')!r} to ON", "bad_reply", 502)
        self.is_on = True
        return reply

    def off(self) -> dict[str, str]:
        reply = self._cmd("OFF", "off")
        if reply.get("state") != "off":
            raise self._error("off", f"the laser answered state={reply.get('state')!r} to OFF", "bad_reply", 502)
        self.is_on = False
        return reply

    def status(self) -> dict[str, str]:
        reply = self._cmd("STATUS?", "status")
        self.is_on = reply.get("state") == "on"
        return reply

    def state(self, backend: str = "serial"):
        st = super().state(backend)
        info = dict(st.info)
        info["is_on"] = self.is_on
        return type(st)(**{**st.__dict__, "info": info})


def safe_off(laser: LaserModule) -> DeviceError | None:
    """Turn the laser off, returning (not raising) the error if that failed.

    The module's own ``ttl_s`` watchdog switches it off in any case.
    """
    try:
        laser.off()
    except DeviceError as exc:
        return exc
    return None
