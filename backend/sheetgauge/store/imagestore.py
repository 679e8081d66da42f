"""Content-addressed image files: ``<data_dir>/images/<sha[:2]>/<sha256>.<ext>``.

Files are written atomically (temporary file in the same directory, fsync, rename, fsync
of the directory), so a crash leaves either the complete file or none; the name is the
SHA-256 of the bytes, so a file is never rewritten and duplicates are stored once.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from sheetgauge.fileio import atomic_write_bytes

EXT = {"png": "png", "tiff": "tif", "bmp": "bmp", "jpeg": "jpg", "dxf": "dxf"}


class ImageStore:
    def __init__(self, root: Path):
        self.root = Path(root)

    def path_for(self, sha256: str, fmt: str) -> Path:
        return self.root / sha256[:2] / f"{sha256}.{EXT[fmt]}"

    def put(self, data: bytes, fmt: str) -> str:
        """Store ``data``; returns its SHA-256 (hex). Idempotent."""
        sha = hashlib.sha256(data).hexdigest()
        path = self.path_for(sha, fmt)
        if path.exists() and path.stat().st_size == len(data):
            return sha
        atomic_write_bytes(path, data)
        return sha

    def get(self, sha256: str, fmt: str) -> bytes:
        data = self.path_for(sha256, fmt).read_bytes()
        if hashlib.sha256(data).hexdigest() != sha256:
            raise OSError(f"image {sha256} on disk does not match its hash (corrupted store)")
        return data

    def exists(self, sha256: str, fmt: str) -> bool:
        return self.path_for(sha256, fmt).exists()
