"""The content-addressed image store: atomic, deduplicated, verified on read."""

from __future__ import annotations

import hashlib
import os
import threading

import pytest

from sheetgauge.store.imagestore import ImageStore


def test_put_names_files_by_sha256_and_deduplicates(tmp_path):
    store = ImageStore(tmp_path)
    data = os.urandom(5000)
    sha = store.put(data, "png")
    assert sha == hashlib.sha256(data).hexdigest()
    path = store.path_for(sha, "png")
    assert path == tmp_path / sha[:2] / f"{sha}.png" and path.read_bytes() == data
    assert store.put(data, "png") == sha
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no temp files left


def test_concurrent_puts_of_many_files_lose_nothing(tmp_path):
    store = ImageStore(tmp_path)
    blobs = [os.urandom(20000) for _ in range(40)]
    out: list[str] = []

    def put(b):
        out.append(store.put(b, "tiff"))

    threads = [threading.Thread(target=put, args=(b,)) for b in blobs + blobs]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(set(out)) == sorted(hashlib.sha256(b).hexdigest() for b in blobs)
    for b in blobs:
        assert store.get(hashlib.sha256(b).hexdigest(), "tiff") == b
    assert not list(tmp_path.rglob(".tmp-*"))


def test_a_corrupted_file_is_detected_on_read(tmp_path):
    store = ImageStore(tmp_path)
    sha = store.put(b"original bytes", "bmp")
    store.path_for(sha, "bmp").write_bytes(b"tampered bytes")
    with pytest.raises(OSError, match="does not match"):
        store.get(sha, "bmp")


def test_a_failed_write_leaves_no_file(tmp_path, monkeypatch):
    store = ImageStore(tmp_path)

    def boom(*_a):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        store.put(b"x" * 100, "png")
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]
