"""sheetgauge.gcpause: the collector is paused inside, restored after, shared by threads."""

import gc
import threading

from sheetgauge import gcpause
from sheetgauge.gcpause import gc_paused


def test_paused_inside_and_restored_after():
    assert gc.isenabled()
    with gc_paused():
        assert not gc.isenabled()
        with gc_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()  # the outer pause still holds
    assert gc.isenabled()


def test_restored_after_an_exception():
    try:
        with gc_paused():
            raise ValueError("x")
    except ValueError:
        pass
    assert gc.isenabled()


def test_a_collector_disabled_before_stays_disabled():
    gc.disable()
    try:
        with gc_paused():
            pass
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_overlapping_pauses_of_threads():
    inside, release = threading.Barrier(3), threading.Event()

    def work():
        with gc_paused():
            inside.wait()
            release.wait()

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    inside.wait()
    assert not gc.isenabled()
    release.set()
    for t in threads:
        t.join()
    assert gc.isenabled()


def test_a_long_chain_of_pauses_ends_with_a_collection(monkeypatch):
    calls = []
    monkeypatch.setattr(gcpause.gc, "collect", lambda *a: calls.append(a) or 0)
    monkeypatch.setattr(gcpause, "MAX_PAUSE_S", -1.0)
    with gc_paused():
        pass
    assert calls and gc.isenabled()


def test_overlapping_pauses_longer_than_the_limit_still_collect(monkeypatch):
    calls = []
    monkeypatch.setattr(gcpause.gc, "collect", lambda *a: calls.append(a) or 0)
    monkeypatch.setattr(gcpause, "MAX_PAUSE_S", -1.0)
    with gc_paused():
        with gc_paused():
            pass
        assert calls  # the inner pause ended past the limit: one collection, the outer still holds
        assert not gc.isenabled()
    assert gc.isenabled()
