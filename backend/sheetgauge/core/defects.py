"""Edge defects: runs of contour points that leave their fitted shape.

A real edge carries burrs (material proud of the nominal edge), nicks (material
missing) and dust specks stuck to it (a dark blob on the glass that touches the edge
joins the part's silhouette).  Once a whole shape (circle, slot, rectangle) is fitted to
the points that agree with it, every contour point has a signed residual ``r_i`` (its
distance to the shape, positive away from the shape's inside) and a flag *off* (it was
left out of the fit).  A defect is a run of consecutive *off* points along the contour
(runs closer than ``MERGE_GAP`` points are one defect: a ragged burr dips back to the
edge between its teeth).

Its sense follows from where the material is: on a hole the material is outside the
shape, so ``r < 0`` is material reaching into the hole (a protrusion) and ``r > 0``
material missing; on an outer contour the other way round.  Protrusions are ``speck``
when compact (depth at least ``SPECK_ASPECT`` times the footprint: a round blob)
and ``burr`` otherwise; recesses are ``nick``.  This is a reading of the silhouette
alone: a flat, long speck cannot be told from a burr.

Sizes: ``depth`` is the largest ``|r|`` of the run, ``length`` its footprint along the
edge (the chord between the run's neighbouring inlier points), ``position`` the point
of largest ``|r|``.  Units are those of the points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EdgeDefect", "defect_runs", "describe_defects", "MERGE_GAP", "SPECK_ASPECT"]

# runs of off points separated by at most this many inliers are one defect (a burr's
# teeth, a speck's ragged outline)
MERGE_GAP = 2
# a protrusion at least this deep for its footprint is a compact blob: a speck of dust
# (a burr from a cut or a punch is long and low: depth a few percent of its length)
SPECK_ASPECT = 0.35


@dataclass(frozen=True)
class EdgeDefect:
    """One defect on a feature's edge.

    ``kind``: "burr" | "nick" | "speck" (see the module docstring);
    ``angle_deg``: polar angle of ``position`` about the feature's centre (image axes:
    from +x toward +y), None on lines; ``position_px``/``position_mm``: the point of
    largest deviation; ``depth_px``/``depth_mm``: that deviation from the fitted edge;
    ``length_px``/``length_mm``: the footprint along the edge; ``n_points``: contour
    points in it; ``index``: (first, last) contour point indices of the run (the input
    contour's indexing).  ``*_mm`` are None in pixel mode.
    """

    kind: str
    angle_deg: float | None
    position_px: tuple[float, float]
    depth_px: float
    length_px: float
    n_points: int
    index: tuple[int, int]
    position_mm: tuple[float, float] | None = None
    depth_mm: float | None = None
    length_mm: float | None = None

    def to_dict(self) -> dict:
        r = lambda v: None if v is None else round(float(v), 6)  # noqa: E731
        return {
            "kind": self.kind,
            "angle_deg": r(self.angle_deg),
            "position_px": [r(v) for v in self.position_px],
            "position_mm": None if self.position_mm is None else [r(v) for v in self.position_mm],
            "depth_px": r(self.depth_px),
            "depth_mm": r(self.depth_mm),
            "length_px": r(self.length_px),
            "length_mm": r(self.length_mm),
            "n_points": int(self.n_points),
        }


def defect_runs(off: np.ndarray, *, closed: bool = True, merge_gap: int = MERGE_GAP) -> list[np.ndarray]:
    """Index runs of consecutive ``off`` points (wrapping round a closed contour), runs
    separated by at most ``merge_gap`` points merged.  Vectorised over the points."""
    off = np.asarray(off, bool)
    n = len(off)
    if not off.any():
        return []
    if off.all():
        return [np.arange(n)]
    # start the scan at an inlier so no run wraps
    start = int(np.flatnonzero(~off)[0]) if closed else 0
    order = np.roll(np.arange(n), -start) if closed else np.arange(n)
    v = off[order].astype(np.int8)
    dv = np.diff(np.concatenate([[0], v, [0]]))
    s = np.flatnonzero(dv == 1)
    e = np.flatnonzero(dv == -1)  # exclusive
    if len(s) > 1 and merge_gap > 0:
        join = (s[1:] - e[:-1]) <= merge_gap
        keep_s = np.concatenate([[True], ~join])
        keep_e = np.concatenate([~join, [True]])
        s, e = s[keep_s], e[keep_e]
    if closed and len(s) > 1 and merge_gap > 0 and (n - e[-1]) + s[0] <= merge_gap:
        # the last run and the first are one across the start point
        first = np.concatenate([order[s[-1]:e[-1]], order[e[-1]:], order[: e[0]]])
        return [first] + [order[a:b] for a, b in zip(s[1:-1], e[1:-1])]
    return [order[a:b] for a, b in zip(s, e)]


def describe_defects(
    runs: list[np.ndarray],
    xy: np.ndarray,
    res: np.ndarray,
    *,
    hole: bool,
    center_px: np.ndarray | None = None,
    xy_px: np.ndarray | None = None,
    res_px: np.ndarray | None = None,
    index_map: np.ndarray | None = None,
) -> tuple[EdgeDefect, ...]:
    """:class:`EdgeDefect` records of the runs (index arrays into ``xy``).

    ``res``: signed residuals (positive away from the shape's inside) in the units of
    ``xy``; ``hole``: the material is outside the shape; ``center_px``: the feature's
    centre in image px, for the polar angle (image axes); ``xy_px``/``res_px``: the same points and residuals in image px when ``xy``
    is in mm (then the records carry both); ``index_map`` maps ``xy``'s indices to the
    caller's contour indices.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if not runs:
        return ()
    mm = xy_px is not None
    P_px = np.asarray(xy_px, dtype=np.float64) if mm else xy
    r_px = np.asarray(res_px, dtype=np.float64) if mm else np.asarray(res, dtype=np.float64)
    res = np.asarray(res, dtype=np.float64)
    flat, starts, lens, k, depth = _run_peaks(runs, res)
    # the footprint: from the inlier before the run to the one after it
    a = (flat[starts] - 1) % len(xy)
    b = (flat[starts + lens - 1] + 1) % len(xy)
    foot = np.hypot(*(xy[b] - xy[a]).T)
    foot_px = np.hypot(*(P_px[b] - P_px[a]).T)
    kind = _defect_kinds(res[k], depth, foot, hole)
    if center_px is None:
        ang = [None] * len(runs)
    else:
        ang = np.degrees(np.arctan2(P_px[k, 1] - center_px[1], P_px[k, 0] - center_px[0])).tolist()
    ends = np.column_stack([flat[starts], flat[starts + lens - 1]])
    if index_map is not None:
        ends = np.asarray(index_map)[ends]
    dpx = np.abs(r_px[k])
    return tuple(
        EdgeDefect(
            kind=str(kind[j]),
            angle_deg=ang[j],
            position_px=(float(P_px[k[j], 0]), float(P_px[k[j], 1])),
            depth_px=float(dpx[j]),
            length_px=float(foot_px[j]),
            n_points=int(lens[j]),
            index=(int(ends[j, 0]), int(ends[j, 1])),
            position_mm=(float(xy[k[j], 0]), float(xy[k[j], 1])) if mm else None,
            depth_mm=float(depth[j]) if mm else None,
            length_mm=float(foot[j]) if mm else None,
        )
        for j in range(len(runs))
    )


def _run_peaks(runs: list[np.ndarray], res: np.ndarray):
    """Every run at once (``reduceat`` over the concatenated runs): ``(flat, starts,
    lens, k, depth)``, the runs' indices end to end, where each run starts in them and
    how long it is, the index of its first point of largest ``|res|`` and that ``|res|``."""
    lens = np.array([len(r) for r in runs])
    flat = np.concatenate(runs)
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
    a_res = np.abs(res[flat])
    peak = np.maximum.reduceat(a_res, starts)
    pos = np.flatnonzero(a_res == np.repeat(peak, lens))
    first = pos[np.searchsorted(pos, starts)]  # the first maximum of each run
    return flat, starts, lens, flat[first], a_res[first]


def _defect_kinds(peak_res: np.ndarray, depth: np.ndarray, foot: np.ndarray, hole: bool) -> np.ndarray:
    """``burr`` (material beyond the edge), ``speck`` (a burr at least ``SPECK_ASPECT``
    times as deep as its footprint is long: dust on the glass) or ``nick`` (material
    missing), from the sign of each run's peak residual."""
    protrudes = peak_res < 0 if hole else peak_res > 0
    return np.where(protrudes, np.where(depth >= SPECK_ASPECT * foot, "speck", "burr"), "nick")
