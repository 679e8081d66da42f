"""Pausing Python's cyclic garbage collector while a large record is built or parsed.

A measurement record holds ~10^5 lists (every contour's points as [x, y] pairs). Building
it (``MeasurementResult.to_dict``), parsing it (``json.loads`` of the stored column) or
validating it (the response schema) creates those containers one by one, and each few
hundred of them start a collection that walks every tracked object of the process, the
new record included: for the 400-hole plate's 5 MB record, 3-7x the work itself
(``json.loads`` 280 -> 40 ms, the schema's validation 200 -> 30 ms, ``to_dict`` 200 -> 40 ms
on this machine). None of these objects is cyclic garbage, so the collector is paused
while they are made and runs again afterwards; reference counting still frees everything
as usual meanwhile.

The pause is process-wide (``gc.disable``) and shared by threads: the collector is
re-enabled when the last overlapping pause ends, and once the collector has been paused
for longer than ``MAX_PAUSE_S`` (overlapping pauses of a busy server), the next pause to
end runs one collection, so a server never goes without one for long.
"""

from __future__ import annotations

import gc
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

MAX_PAUSE_S = 5.0

_lock = threading.Lock()
_depth = 0
_reenable = False
_since = 0.0


@contextmanager
def gc_paused() -> Iterator[None]:
    global _depth, _reenable, _since
    with _lock:
        if _depth == 0:
            _reenable = gc.isenabled()
            _since = time.monotonic()
            gc.disable()
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            now = time.monotonic()
            collect = now - _since > MAX_PAUSE_S
            if collect:
                _since = now  # the next collection is due MAX_PAUSE_S from here
            if _depth == 0 and _reenable:
                gc.enable()
        if collect:
            gc.collect()
