"""Ground-truth records and their JSON/PNG I/O.

Every record is a frozen dataclass of plain values (floats, ints, strings, tuples and
nested records), so ``to_dict()`` is JSON-serialisable and ``from_dict`` rebuilds an
equal record. Pixel coordinates follow ``core/camera.py`` (origin at the centre of the
top-left pixel); lengths are mm unless a name ends in ``_px``.

``save(path, image, truth)`` writes ``path`` (PNG; 8-bit, or 16-bit for 12/16-bit
images) and the truth as JSON beside it (same name, ``.json``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from pathlib import Path
from typing import Any

import cv2
import numpy as np

__all__ = ["Record", "fit_ellipse", "save", "load_truth", "to_jsonable"]


def to_jsonable(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: to_jsonable(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _build(tp: Any, v: Any) -> Any:
    if v is None:
        return None
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        non_none = [a for a in args if a is not type(None)]
        return _build(non_none[0], v) if non_none else v
    if dataclasses.is_dataclass(tp):
        return tp.from_dict(v) if hasattr(tp, "from_dict") else _from_dict(tp, v)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_build(args[0], x) for x in v)
        if args:
            return tuple(_build(a, x) for a, x in zip(args, v))
        return tuple(v)
    if origin is dict:
        return {k: _build(args[1], x) for k, x in v.items()} if args else dict(v)
    if tp is float:
        return float(v)
    if tp is int:
        return int(v)
    return v


def _from_dict(cls: type, d: dict) -> Any:
    hints = typing.get_type_hints(cls)
    kw = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.name in d:
            kw[f.name] = _build(hints[f.name], d[f.name])
    return cls(**kw)


class Record:
    """Mixin: ``to_dict()`` / ``from_dict()`` for frozen truth dataclasses."""

    def to_dict(self) -> dict:
        return to_jsonable(self)

    @classmethod
    def from_dict(cls, d: dict):
        return _from_dict(cls, d)


def fit_ellipse(points: np.ndarray) -> tuple[tuple[float, float], tuple[float, float], float]:
    """Least-squares conic through points (N, 2) -> (centre, (semi_major, semi_minor),
    angle_deg of the major axis). Exact for points on an ellipse."""
    p = np.asarray(points, dtype=np.float64)
    m = p.mean(axis=0)
    s = max(float(np.abs(p - m).max()), 1e-12)
    q = (p - m) / s
    x, y = q[:, 0], q[:, 1]
    M = np.column_stack([x * x, x * y, y * y, x, y, np.ones_like(x)])
    _, _, vt = np.linalg.svd(M, full_matrices=False)
    A, B, C, D, E, F = vt[-1]
    det = 4 * A * C - B * B
    xc = (B * E - 2 * C * D) / det
    yc = (B * D - 2 * A * E) / det
    # value at centre, then the quadratic form's eigen-decomposition
    F0 = A * xc * xc + B * xc * yc + C * yc * yc + D * xc + E * yc + F
    Q = np.array([[A, B / 2], [B / 2, C]])
    w, V = np.linalg.eigh(Q)
    axes = np.sqrt(np.abs(F0 / w)) * s
    i_major = int(np.argmax(axes))
    vmaj = V[:, i_major]
    ang = math.degrees(math.atan2(vmaj[1], vmaj[0])) % 180.0
    center = (float(xc * s + m[0]), float(yc * s + m[1]))
    return center, (float(axes[i_major]), float(axes[1 - i_major])), float(ang)


def save(path: str | Path, image: np.ndarray, truth: Any) -> tuple[Path, Path]:
    """Write ``image`` as PNG at ``path`` and ``truth.to_dict()`` as JSON beside it."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        path = path.with_suffix(".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    if image.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"save writes 8- or 16-bit images, got {image.dtype}")
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")
    jpath = path.with_suffix(".json")
    d = truth.to_dict() if hasattr(truth, "to_dict") else to_jsonable(truth)
    jpath.write_text(json.dumps(d, indent=1))
    return path, jpath


def load_truth(path: str | Path, cls: type | None = None) -> Any:
    """Read the JSON truth beside ``path`` (the PNG or the JSON itself); with ``cls``
    rebuild the record, else return the dict."""
    path = Path(path).with_suffix(".json")
    d = json.loads(path.read_text())
    return cls.from_dict(d) if cls is not None else d
