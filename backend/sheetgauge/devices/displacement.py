"""A laser displacement sensor on a serial line: protocol SGD/1
(``docs/protocols/displacement.md``), an alternative source of the part thickness.

Commands and replies are ASCII, comma-separated, terminated by CR (0x0D)::

    ID        -> ID,<vendor>,<model>,<serial>,<min_mm>,<max_mm>
    M[,<n>]   -> M,<signed distance mm, 4 decimals>  | M,OVER | M,UNDER | M,NOSIG
    (error)   -> ER,<cmd>,<nn>     01 unknown command, 02 bad argument, 03 not ready

The sensor looks straight down at the measurement plane from ``reference_mm`` (its
reading with nothing under it); a part of thickness T reads ``reference_mm - T``.
"""

from __future__ import annotations

import re

from .lineproto import LineDevice

__all__ = ["DisplacementSensor", "PROTOCOL", "ERROR_CODES"]

PROTOCOL = "SGD/1"
ERROR_CODES = {"01": "unknown command", "02": "bad argument", "03": "not ready"}
_VALUE = re.compile(r"^[+-]\d{1,4}\.\d{4}$")
_OUT_OF_RANGE = {
    "OVER": "the target is beyond the far end of the range (nothing under the sensor?)",
    "UNDER": "the target is closer than the near end of the range",
    "NOSIG": "no light came back (a dark, glossy or tilted surface?)",
}


class DisplacementSensor(LineDevice):
    """Client of an SGD/1 displacement sensor."""

    name = "displacement"
    kind = "displacement_sensor"
    code_prefix = "displacement"
    eol = b"\r"

    def __init__(self, url: str, *, reference_mm: float | None = None, averages: int = 8, **kw):
        super().__init__(url, **kw)
        self.reference_mm = reference_mm
        self.averages = int(averages)
        self.last_distance_mm: float | None = None

    def _check_reply(self, command: str, text: str, action: str):
        cmd = command.split(",")[0]
        parts = text.split(",")
        if len(parts) == 3 and parts[0] == "ER" and parts[1] == cmd:
            why = ERROR_CODES.get(parts[2], f"error {parts[2]}")
            raise self._error(action, f"the sensor refused {command!r}: {why}", "refused", 502)
        if not parts or parts[0] != cmd:
            raise self._error(action, f"unexpected reply to {cmd}: {text[:80]!r}", "bad_reply", 502)
        return parts[1:]

    def identify(self) -> dict:
        fields = self.transact("ID", "identify")
        if len(fields) != 5:
            raise self._error("identify", f"ID reply has {len(fields)} fields, expected 5: {fields!r}", "bad_reply", 502)
        try:
            lo, hi = float(fields[3]), float(fields[4])
        except ValueError:
            raise self._error("identify", f"ID range is not numeric: {fields[3:]!r}", "bad_reply", 502) from None
        info = {"vendor": fields[0], "model": fields[1], "serial": fields[2], "range_mm": [lo, hi]}
        self.info = {"protocol": PROTOCOL, **info}
        return info

    def measure(self, averages: int | None = None) -> float:
        """One (averaged) distance reading in mm."""
        n = self.averages if averages is None else int(averages)
        if not 1 <= n <= 64:
            raise ValueError(f"averages must be 1..64, got {n}")
        action = f"measure (M,{n})"
        fields = self.transact(f"M,{n}", action)
        if len(fields) != 1:
            raise self._error(action, f"M reply has {len(fields)} fields: {fields!r}", "bad_reply", 502)
        value = fields[0]
        if value in _OUT_OF_RANGE:
            raise self._error(action, f"{value}: {_OUT_OF_RANGE[value]}", "out_of_range", 502)
        if not _VALUE.match(value):
            raise self._error(action, f"distance {value!r} is not a number of the protocol", "bad_reply", 502)
        self.last_distance_mm = float(value)
        return self.last_distance_mm

    def thickness_mm(self, averages: int | None = None) -> float:
        """Part thickness = reference distance − measured distance."""
        if self.reference_mm is None:
            raise self._error(
                "thickness", "no reference distance configured (SHEETGAUGE_DISPLACEMENT_REFERENCE_MM)",
                "not_configured", 503,
            )
        return float(self.reference_mm) - self.measure(averages)
