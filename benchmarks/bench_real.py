"""Real backlit washers: the product's own ``measure_part`` (pixel mode) against a CMM.

Data: ``../shared/real/washers-backlit/`` beside the repository (35 images, ids 11-45,
2048 x 1536, telecentric, backlit; ``cmm.csv`` with the CMM's least-squares inner and
outer diameters, roundness and concentricity; MIT licence).  Not part of the
repository: the benchmark says so and stops when it is absent.

Protocol (the pixel scale is not given): both methods give inner and outer diameters in
px; a scale ``s`` (mm/px) and an edge bias ``b`` (px, the edge's offset along the
material normal: + on the outer diameter, - on the inner) are fitted on ids 11-25 by
linear least squares, ``D = s (d_outer + 2 b)``, ``D = s (d_inner - 2 b)``, and predict
the CMM diameters of ids 26-45.  Concentricity: Pearson correlation of the centre
distance (px) with the CMM's concentricity over all 35 washers (scale-free).  Roundness:
per washer, ours (the inliers' filtered profile, 15 UPR, and the raw peak-to-valley,
in um with the fitted scale) beside the CMM's.

Naive baseline (issue 10's "naive threshold + algebraic circle"): a fixed
threshold at grey 128 (the middle of the 8-bit range), ``cv2.findContours``, Kasa's
algebraic circle on the largest dark region's outer contour and its largest hole; scale
and bias fitted the same way.  The same with Otsu's threshold is shown beside it: on
these images Otsu picks grey 134, where a dust speck joins one washer's hole contour.
"pooled" RMS is over the inner and outer errors together (40 values): the figure issue
10's 7.4 um for the naive and its goal of 4 um are.

Diagnosis (why the holes miss): the edge read at 25 / 50 / 75 % of each edge's own
profile; the hole circle fitted four ways (the pipeline's robust fit, a least-squares
circle through every valid point, the same without the points of dust specks, the naive
one); which CMM figure (least-squares, min, max diameter) the image predicts best; the
share of the inner error held by the three worst washers; the CMM concentricity's
definition checked against the data set's own normalised column.

Timing: the ``features`` stage of ``measure_part`` (its own ``timings_ms``), median over
the washers, and its ratio to a bare ``cv2.Canny`` on the same image timed right after
(median of the per-image ratios; the machine is shared); the same on the simulator's
400-hole perforated plate (the cost must stay linear in the holes).

Run: ``python benchmarks/bench_real.py [--repeat N] [--plate-runs N]``.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import md_table, write_section  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "real" / "washers-backlit"
TRAIN = range(11, 26)
TEST = range(26, 46)
# the pipeline's default segment tolerance (px) and whole-circle tolerance, as
# measure_part passes them to segment_contour (for the records it does not emit yet)
SEGMENT_TOL_PX = 0.4
# fixed thresholds (grey values, 8-bit) for the naive method: is the inner error the
# grey level's?  (part ~15, backlight 255, clipped)
LEVELS = (60, 133, 200)
# the naive baseline's threshold: the middle of the 8-bit range (issue 10's naive figures)
NAIVE_LEVEL = 128
# edge read at these fractions of each edge's own step (dark + f (bright - dark))
EDGE_FRACTIONS = (0.25, 0.5, 0.75)


def _cmm() -> dict[int, dict[str, float]]:
    with open(DATA / "cmm.csv", newline="") as fh:
        return {int(r["id"]): {k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)}


def _naive(g: np.ndarray, level: float | None = NAIVE_LEVEL):
    """(outer d, inner d, centre distance) in px: a threshold at ``level`` (None: Otsu's)
    + findContours + Kasa."""
    from sheetgauge.core.fitting import fit_circle_algebraic

    if level is None:
        _, m = cv2.threshold(g, 0, 1, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
    else:
        m = (g < level).astype(np.uint8)
    cs, h = cv2.findContours(m, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    h = h[0]
    area = [abs(cv2.contourArea(c)) for c in cs]
    top = max((k for k in range(len(cs)) if h[k][3] < 0), key=lambda k: area[k])
    hole = max((k for k in range(len(cs)) if h[k][3] == top), key=lambda k: area[k])
    co, ro = fit_circle_algebraic(cs[top][:, 0, :].astype(np.float64))
    ci, ri = fit_circle_algebraic(cs[hole][:, 0, :].astype(np.float64))
    return 2 * ro, 2 * ri, float(np.hypot(*(co - ci)))


def _ours(img: np.ndarray, g: np.ndarray):
    """measure_part in pixel mode: the outer circle and the largest hole's circle, the
    features timing and the roundness and defects of both (px)."""
    from sheetgauge.core.features import segment_contour
    from sheetgauge.core.pipeline import measure_part

    r = measure_part(img)
    t0 = time.perf_counter()
    cv2.Canny(g, 50, 150)
    canny_ms = (time.perf_counter() - t0) * 1e3
    outer = [c for c in r.circles if c["kind"] == "outer"]
    holes = sorted((c for c in r.circles if c["kind"] == "hole"), key=lambda c: -c["diameter"])
    recs = {}
    for c in outer[:1] + holes[:1]:
        if "defects" in c and "roundness_filtered" in c:  # the pipeline emits the record's fields
            recs[c["contour_id"]] = {"roundness_filtered": c["roundness_filtered"], "roundness": c["roundness"],
                                     "defects": c["defects"]}
            continue
        # (a pipeline that emits only the api-v1 fields: the same call as its features stage)
        mc = next(m for m in r.contours if m.id == c["contour_id"])
        f = segment_contour(mc.xy, tol=SEGMENT_TOL_PX, valid=mc.valid, closed=True, circle_tol=2 * SEGMENT_TOL_PX,
                            hole=mc.kind == "hole")
        recs[c["contour_id"]] = {"roundness_filtered": f.shape.roundness_filtered_px, "roundness": f.shape.roundness_px,
                                 "defects": [d.to_dict() for d in f.defects]}
    return r, outer[:1], holes[:1], recs, r.timings_ms["features"], canny_ms


def _features_cpu(r, g: np.ndarray) -> tuple[float, float]:
    """CPU time (ms, ``time.process_time``) of the features stage's fits: the same
    ``segment_contour`` call as the pipeline's on every contour of every part of the
    result, and of a bare ``cv2.Canny`` on the image.  CPU time is what the fits cost
    this process, whatever else the shared machine runs (the stage's own wall-clock
    timing includes the waits)."""
    from sheetgauge.core.features import segment_contour

    t0 = time.process_time()
    for part in r.parts:
        for mc in part.features.contours:
            if mc.valid.sum() >= 8:
                segment_contour(mc.xy, tol=SEGMENT_TOL_PX, valid=mc.valid, closed=True, circle_tol=2 * SEGMENT_TOL_PX,
                                hole=mc.kind == "hole")
    fit = (time.process_time() - t0) * 1e3
    t0 = time.process_time()
    cv2.Canny(g, 50, 150)
    return fit, (time.process_time() - t0) * 1e3


def _two_point(r, c) -> tuple[float, float]:
    """The smallest and largest two-point diameter (px) of a measured circle's edge
    points: radii about its centre, medians in 2-degree sectors, opposite sectors summed
    (what a CMM's min / max diameter reads)."""
    mc = next(m for m in r.contours if m.id == c["contour_id"])
    P = mc.xy[mc.valid]
    d = P - np.asarray(c["center"])
    th = np.arctan2(d[:, 1], d[:, 0])
    rr = np.hypot(d[:, 0], d[:, 1])
    rr = rr - np.median(rr)
    b = np.floor((th + np.pi) / (2 * np.pi) * 180).astype(int) % 180
    med = np.array([np.median(rr[b == k]) if (b == k).any() else np.nan for k in range(180)])
    two = med[:90] + med[90:] + c["diameter"]
    return float(np.nanmin(two)), float(np.nanmax(two))


PROFILE_S = np.arange(-4.0, 6.01, 0.5)  # px along the normal from the edge, + into the material


def _edge_profile(g: np.ndarray, r, c) -> np.ndarray:
    """The median grey profile across a measured circle's edge (radial normals, + into
    the material), sampled at ``PROFILE_S`` from every valid edge point."""
    mc = next(m for m in r.contours if m.id == c["contour_id"])
    P = mc.xy[mc.valid]
    u = P - np.asarray(c["center"])
    u /= np.hypot(u[:, 0], u[:, 1])[:, None]
    if c["kind"] == "outer":
        u = -u
    X = (P[:, None, 0] + PROFILE_S[None, :] * u[:, None, 0]).astype(np.float32)
    Y = (P[:, None, 1] + PROFILE_S[None, :] * u[:, None, 1]).astype(np.float32)
    return np.median(cv2.remap(g.astype(np.float32), X, Y, cv2.INTER_LINEAR), axis=0)


def _contour_sigma(g: np.ndarray, r, c) -> float:
    """The blur sigma (px) of one edge alone: the edge-profile model fitted across the
    measured circle's edge points with the blur free, on this contour only (the pipeline
    fits one sigma for all the contours of an image)."""
    from sheetgauge.core.upper_edge import contour_frame, fit_edge_profiles

    mc = next(m for m in r.contours if m.id == c["contour_id"])
    P = mc.upper_px[mc.valid]
    t, m, k = contour_frame(P, g)
    return float(np.median(fit_edge_profiles(g, P, m, t, None, kappa_m=k).sigma))


def _crossing(prof: np.ndarray, frac: float) -> float:
    """Where (px along ``PROFILE_S``, + into the material) an edge profile, bright
    outside and dark in the material, crosses ``dark + frac (bright - dark)``."""
    dark, bright = float(prof[-1]), float(prof[0])
    lv = dark + frac * (bright - dark)
    j = int(np.flatnonzero((prof[:-1] >= lv) & (prof[1:] < lv))[0])
    return float(PROFILE_S[j] + (prof[j] - lv) / (prof[j] - prof[j + 1]) * (PROFILE_S[j + 1] - PROFILE_S[j]))


def _ls_variants(r, c) -> dict[str, tuple[np.ndarray, float]]:
    """A measured circle refitted by plain least squares (no rejection): through every
    valid edge point, and through all of them but the points of the dust specks the
    pipeline's defect records name (burrs and nicks are the part's material and stay,
    as in an ISO 12181 least-squares association).  {name: (centre, diameter)} in px."""
    from sheetgauge.core.features import segment_contour
    from sheetgauge.core.fitting import fit_circle

    mc = next(m for m in r.contours if m.id == c["contour_id"])
    f = segment_contour(mc.xy, tol=SEGMENT_TOL_PX, valid=mc.valid, closed=True, circle_tol=2 * SEGMENT_TOL_PX,
                        hole=mc.kind == "hole")
    keep = mc.valid.copy()
    n = len(keep)
    for d in f.defects:
        if d.kind == "speck":
            a, b = d.index
            keep[(np.arange(a, b + 1 if b >= a else b + 1 + n)) % n] = False
    out = {}
    for name, m in (("ls_all", mc.valid), ("ls_no_specks", keep)):
        fit = fit_circle(mc.xy, keep=m, max_rounds=0)
        out[name] = (np.asarray(fit.center), 2 * float(fit.radius))
    return out


def _plate_timing(runs: int) -> str:
    """The features stage on the simulator's perforated plate (400 holes of 10 mm, 8 MP,
    mm mode, T = 2 mm): the cost per hole, against a bare cv2.Canny on the image; and the
    CPU time of the same fits (``segment_contour`` on every contour, as the stage calls
    it in mm mode)."""
    from sheetgauge.core.features import segment_contour
    from sheetgauge.core.pipeline import measure_part
    from sheetgauge.core.thickness import to_plane
    from sheetgauge.sim.geometry import perforated_plate
    from sheetgauge.sim.station import SimStation

    st = SimStation.default()
    img, _ = st.render_part(perforated_plate(2.0), seed=1, with_truth=False)
    h, w = img.shape[:2]
    c2 = to_plane(st.camera, st.plane, np.array([[w / 2, h / 2], [w / 2 + 1, h / 2]]), 2.0)
    tol = SEGMENT_TOL_PX * float(np.hypot(*(c2[1] - c2[0])))  # the stage's tolerance in mm
    feat, canny, ratio, found, cpu, cpu_c = [], [], [], [], [], []
    for _ in range(runs):
        r = measure_part(img, camera=st.camera, plane=st.plane, thickness_mm=2.0)
        t0 = time.perf_counter()
        cv2.Canny(img, 50, 150)
        c = (time.perf_counter() - t0) * 1e3
        feat.append(r.timings_ms["features"])
        canny.append(c)
        ratio.append(r.timings_ms["features"] / c)
        found.append(sum(1 for x in r.circles if x["kind"] == "hole"))
        t0 = time.process_time()
        for mc in r.contours:
            segment_contour(mc.xy, tol=tol, valid=mc.valid, closed=True, circle_tol=2 * tol, points_px=mc.upper_px,
                            hole=mc.kind == "hole")
        cpu.append((time.process_time() - t0) * 1e3)
        t0 = time.process_time()
        cv2.Canny(img, 50, 150)
        cpu_c.append((time.process_time() - t0) * 1e3)
    n = len(r.contours) - 1
    return (f"Perforated plate (simulator, {img.shape[1]}x{img.shape[0]}, 400 holes, mm mode, T = 2 mm; {runs} runs): "
            f"{min(found)}-{max(found)} hole circles found; features stage median **{statistics.median(feat):.0f} ms** "
            f"({statistics.median(feat) / 400:.2f} ms per hole), bare `cv2.Canny` {statistics.median(canny):.1f} ms; "
            f"features / Canny median **{statistics.median(ratio):.1f}x**. CPU time of the same fits "
            f"(`segment_contour` on the outline and the {n} holes): median **{statistics.median(cpu):.0f} ms** "
            f"({statistics.median(cpu) / max(n, 1):.2f} ms per hole), bare `cv2.Canny` {statistics.median(cpu_c):.1f} ms CPU.")


def _fit_scale_bias(do, di, Do, Di, train):
    A = np.concatenate([np.column_stack([do, 2 * np.ones_like(do)]), np.column_stack([di, -2 * np.ones_like(di)])])
    y = np.concatenate([Do, Di])
    m = np.concatenate([train, train])
    (s, sb), *_ = np.linalg.lstsq(A[m], y[m], rcond=None)
    return float(s), float(sb / s)


def _errors(do, di, Do, Di, s, b, test):
    eo = (s * (do + 2 * b) - Do)[test] * 1e3
    ei = (s * (di - 2 * b) - Di)[test] * 1e3
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    return {"outer_rms": rms(eo), "outer_worst": float(np.abs(eo).max()), "inner_rms": rms(ei),
            "inner_worst": float(np.abs(ei).max()), "all_rms": rms(np.r_[eo, ei]),
            "all_worst": float(np.abs(np.r_[eo, ei]).max()), "eo": eo, "ei": ei}


def _evaluate(R: list[dict], cmm, inner_col: str = "inner_d_mm") -> dict:
    """Scale and bias fitted on the training ids, errors on the test ids, and the
    concentricity correlations, for rows {id, do, di, conc} (px)."""
    idv = np.array([x["id"] for x in R])
    do = np.array([x["do"] for x in R])
    di = np.array([x["di"] for x in R])
    cc = np.array([x["conc"] for x in R])
    Do = np.array([cmm[k]["outer_d_mm"] for k in idv])
    Di = np.array([cmm[k][inner_col] for k in idv])
    C = np.array([cmm[k]["concentricity_mm"] for k in idv])
    train = (idv >= TRAIN.start) & (idv < TRAIN.stop)
    test = (idv >= TEST.start) & (idv < TEST.stop)
    s, b = _fit_scale_bias(do, di, Do, Di, train)
    e = _errors(do, di, Do, Di, s, b, test)
    e.update(s=s, b=b, corr=float(np.corrcoef(cc, C)[0, 1]), corr_test=float(np.corrcoef(cc[test], C[test])[0, 1]),
             ids=idv, test=test, n_test=int(test.sum()),
             ei_all=(s * (di - 2 * b) - Di) * 1e3, eo_all=(s * (do + 2 * b) - Do) * 1e3, cc=cc, C=C)
    return e


def _diagnosis(rows, naive, otsu, otsu_lv, res, cmm) -> list[str]:
    """Why the holes miss: the lines of the benchmark's diagnosis (see the module
    docstring), each computed from this run."""
    out = []
    ours = res["ours"]
    out.append(f"Goal (issue 10): pooled RMS <= 4 um and concentricity r >= 0.97; ours: {ours['all_rms']:.2f} um and "
               f"{ours['corr']:.3f} -- {'met' if ours['all_rms'] <= 4 and ours['corr'] >= 0.97 else 'not met'}.")
    # the two naive thresholds: where do they differ?
    dd = np.array([[a["di"] - b["di"], a["conc"] - b["conc"]] for a, b in zip(otsu, naive)])
    k = int(np.argmax(np.abs(dd).max(axis=1)))
    rest = np.delete(np.abs(dd), k, axis=0).max(axis=0)
    out.append(f"The two naive thresholds (grey {NAIVE_LEVEL} and Otsu's) differ by hole diameter "
               f"{dd[k, 0]:+.2f} px and centre distance {dd[k, 1]:+.2f} px on washer {naive[k]['id']} (a dust speck "
               f"joins the hole's contour at Otsu's grey {otsu_lv[k]:.0f}), by at most {rest[0]:.2f} / {rest[1]:.2f} px "
               f"on the other washers (the level's own shift of the edge, absorbed by the bias).")
    co = np.array([x["co"] for x in rows])
    out.append(f"Every washer lies on the same spot of the field (outer centres within {np.ptp(co[:, 0]):.1f} x "
               f"{np.ptp(co[:, 1]):.1f} px): a scale or distortion varying over the field is the same for all and "
               "is absorbed by the fitted scale and bias.")
    # the edge read at fixed fractions of each edge's own profile
    txt, tab = [], []
    for f in EDGE_FRACTIONS:
        xo = np.array([_crossing(x["prof_o"], f) for x in rows])
        xi = np.array([_crossing(x["prof_i"], f) for x in rows])
        R = [dict(id=x["id"], do=x["do"] - 2 * a, di=x["di"] + 2 * b, conc=x["conc"]) for x, a, b in zip(rows, xo, xi)]
        e = _evaluate(R, cmm)
        sc = ours["s"] * 1e3
        tab.append(f"{f:.0%}: the edge {np.median(xo):+.2f} / {np.median(xi):+.2f} px from ours (outer / hole, median), "
                   f"washer-to-washer SD {2 * xo.std() * sc:.2f} / {2 * xi.std() * sc:.2f} um in diameter; inner RMS "
                   f"{e['inner_rms']:.2f} um, pooled {e['all_rms']:.2f} um")
    out.append("The edge taken at a fraction of each edge's own step (its median profile across the contour, "
               "dark + f (bright - dark)): " + "; ".join(tab) + ". The profile's shape (its 25 % and 75 % points "
               "against ours) varies from washer to washer by under a um in diameter: no level read on it moves one "
               "washer's hole against another's by the errors above.")
    # the hole circle fitted four ways
    fits = {"ours (robust fit, defects out)": rows,
            "least squares, every valid point": [dict(id=x["id"], do=x["ls_o"]["ls_all"][1], di=x["ls_i"]["ls_all"][1],
                                                     conc=float(np.hypot(*(x["ls_o"]["ls_all"][0] - x["ls_i"]["ls_all"][0]))))
                                                for x in rows],
            "least squares, dust specks out (burrs, nicks kept)": [
                dict(id=x["id"], do=x["ls_o"]["ls_no_specks"][1], di=x["ls_i"]["ls_no_specks"][1],
                     conc=float(np.hypot(*(x["ls_o"]["ls_no_specks"][0] - x["ls_i"]["ls_no_specks"][0])))) for x in rows],
            f"naive (grey {NAIVE_LEVEL})": naive}
    ft = []
    ev = {name: _evaluate(R, cmm) for name, R in fits.items()}
    for name, e in ev.items():
        d = e["ei_all"] - ours["ei_all"]
        far = [f"{i}: {v:+.1f}" for i, v in zip(e["ids"], d) if abs(v) > 2]
        ft.append([name, f"{e['inner_rms']:.2f}", f"{e['all_rms']:.2f}", f"{e['corr']:.3f}", f"{np.sqrt(np.mean(d**2)):.2f}",
                   ", ".join(far) or "-"])
    out.append("")
    out.append("The circles fitted four ways (same scale-and-bias protocol each):")
    out.append("")
    out.append(md_table(["fit", "inner RMS um", "pooled RMS um", "concentricity r", "inner vs ours, RMS um (35)",
                         "washers > 2 um from ours (um)"], ft))
    out.append("")
    # the blur as a proxy: one more constant fitted on the training ids
    so, si = np.array([x["sig_o"] for x in rows]), np.array([x["sig_i"] for x in rows])
    ids_ = np.array([x["id"] for x in rows])
    do, di = np.array([x["do"] for x in rows]), np.array([x["di"] for x in rows])
    Do = np.array([cmm[i]["outer_d_mm"] for i in ids_])
    Di = np.array([cmm[i]["inner_d_mm"] for i in ids_])
    tr, te = (ids_ >= TRAIN.start) & (ids_ < TRAIN.stop), (ids_ >= TEST.start) & (ids_ < TEST.stop)
    m = float(np.median(np.r_[so, si]))
    A = np.r_[np.c_[do, 2 * np.ones_like(do), -2 * (so - m)], np.c_[di, -2 * np.ones_like(di), 2 * (si - m)]]
    (p_s, p_sb, p_sk), *_ = np.linalg.lstsq(A[np.r_[tr, tr]], np.r_[Do, Di][np.r_[tr, tr]], rcond=None)
    e3 = (A @ np.array([p_s, p_sb, p_sk]) - np.r_[Do, Di]) * 1e3
    eo3, ei3 = e3[: len(do)][te], e3[len(do):][te]
    out.append(f"The blur as a proxy (the edge read k (sigma - median) further into the material, k fitted with the scale "
               f"and bias on ids {TRAIN.start}-{TRAIN.stop - 1}; sigma fitted on each contour alone, SD "
               f"{so.std():.3f} px on outer edges, {si.std():.3f} px on holes): k = {-p_sk / p_s:+.1f} px per px, inner "
               f"RMS {np.sqrt(np.mean(ei3 ** 2)):.2f} um, outer {np.sqrt(np.mean(eo3 ** 2)):.2f} um, pooled "
               f"{np.sqrt(np.mean(np.r_[ei3, eo3] ** 2)):.2f} um. A blur change of {si.std():.3f} px moves a blurred "
               f"step's 25 % and 75 % points by {0.674 * si.std():.3f} px and its 50 % point not at all, so a lever of "
               f"{abs(p_sk / p_s):.0f} px per px is not the blur moving our edge: the blur varies with the part (perhaps "
               "with how far from focus the section that forms the silhouette lies), and using it takes a constant "
               "fitted to the CMM.")
    # how concentrated the inner error is
    ei = ours["ei"]
    tid = ours["ids"][ours["test"]]
    top = np.argsort(-np.abs(ei))[:3]
    keep = np.setdiff1d(np.arange(len(ei)), top)
    eo_t = ours["eo"]
    out.append(f"The three largest test inner errors (washers {', '.join(str(tid[j]) for j in top)}: "
               f"{', '.join(f'{ei[j]:+.1f}' for j in top)} um) hold {np.sum(ei[top] ** 2) / np.sum(ei ** 2):.0%} of the "
               f"inner squared error; without them (a diagnosis, not a result: they are chosen by their CMM error) "
               f"inner RMS {np.sqrt(np.mean(ei[keep] ** 2)):.2f} um, pooled {np.sqrt(np.mean(np.r_[ei[keep], eo_t[keep]] ** 2)):.2f} um. "
               "Their defects and roundness are in the table below.")
    # which CMM figure of the hole the image predicts
    cols = {"least squares": "inner_d_mm", "min": "inner_d_min_mm", "max": "inner_d_max_mm"}
    ct = [f"{k} {_evaluate(rows, cmm, c)['inner_rms']:.2f} um" for k, c in cols.items()]
    ids = ours["ids"]
    ea = ours["ei_all"]
    corr = {k: np.corrcoef(ea, [cmm[i][c] for i in ids])[0, 1] for k, c in
            (("roundness", "inner_roundness_mm"),)}
    spread = np.array([cmm[i]["inner_d_max_mm"] - cmm[i]["inner_d_min_mm"] for i in ids])
    out.append(f"Which CMM hole diameter the image predicts (inner test RMS with the CMM's least-squares / min / max "
               f"diameter as the target): {'; '.join(ct)}. The inner error against the CMM's inner roundness: r "
               f"{corr['roundness']:+.2f}; against its max - min spread: r {np.corrcoef(ea, spread)[0, 1]:+.2f}.")
    # concentricity: the CMM's definition and the residual
    C = ours["C"]
    Di = np.array([cmm[i]["inner_d_mm"] for i in ids])
    pct = np.array([cmm[i]["normalized_concentricity_pct"] for i in ids])
    dev = float(np.max(np.abs(pct - 100 * C / (2 * Di)) / pct))
    dist = ours["s"] * ours["cc"]
    p = np.polyfit(2 * dist, C, 1)
    resid = (C - np.polyval(p, 2 * dist)) * 1e3
    out.append(f"Concentricity: the data set's normalised column equals concentricity / (2 x inner diameter) to "
               f"{dev:.1e} (relative), so the CMM's concentricity is a zone diameter, twice the centre distance "
               f"(the normalised figure is the distance over the diameter). Against twice our centre distance: slope "
               f"{p[0]:.2f}, intercept {p[1] * 1e3:+.1f} um, residual SD {resid.std():.1f} um over {len(C)} washers "
               f"(largest {', '.join(f'{i}: {v:+.1f}' for i, v in sorted(zip(ids, resid), key=lambda t: -abs(t[1]))[:3])} um); "
               f"the four fits above give r {min(e['corr'] for e in ev.values()):.3f}-{max(e['corr'] for e in ev.values()):.3f}; "
               f"our centre distance's own standard error (the two centres' SE added) is "
               f"{np.median([x['se'] for x in rows]) * ours['s'] * 1e3:.2f} um median.")
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=1, help="measure each image this many times (timing)")
    ap.add_argument("--plate-runs", type=int, default=3, help="runs of the perforated-plate timing (0: skip)")
    args = ap.parse_args(argv)
    if not (DATA / "cmm.csv").is_file():
        body = f"The real-washer data set is absent (looked for `{DATA}`): nothing measured."
        print(body, file=sys.stderr)
        write_section("real", "Real backlit washers (CMM reference)", body)
        return 0
    cmm = _cmm()
    ids = [i for i in sorted(cmm) if (DATA / "images" / f"{i:04d}.png").is_file()]
    rows, nrows, orows, otsu_lv, feat_ms, canny_ms, ratios, levels, cpu = [], [], [], [], [], [], [], [], []
    both = 0
    missing = []
    for i in ids:
        img = cv2.imread(str(DATA / "images" / f"{i:04d}.png"), cv2.IMREAD_UNCHANGED)
        g = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        for _ in range(args.repeat):
            r, outer, hole, recs, fm, cm = _ours(img, g)
            cpu.append(_features_cpu(r, g))
            feat_ms.append(fm)
            canny_ms.append(cm)
            ratios.append(fm / cm)
        nrows.append((i, *_naive(g)))
        orows.append((i, *_naive(g, None)))
        otsu_lv.append(cv2.threshold(g, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)[0])
        if not (outer and hole):
            missing.append(i)
            continue
        both += 1
        o, h = outer[0], hole[0]
        ro, rh = recs[o["contour_id"]], recs[h["contour_id"]]
        conc = float(np.hypot(*(np.subtract(o["center"], h["center"]))))
        levels.append((i, *[_naive(g, lv) for lv in LEVELS]))
        rows.append({
            "id": i, "do": o["diameter"], "di": h["diameter"], "conc": conc, "co": np.asarray(o["center"]),
            "se": float(np.hypot(*o["center_se"])) + float(np.hypot(*h["center_se"])),
            "rnd_o": ro["roundness_filtered"], "rnd_i": rh["roundness_filtered"],
            "raw_o": ro["roundness"], "raw_i": rh["roundness"],
            "def_o": ro["defects"], "def_i": rh["defects"],
            "two_o": _two_point(r, o), "two_i": _two_point(r, h),
            "prof_o": _edge_profile(g, r, o), "prof_i": _edge_profile(g, r, h),
            "sig_o": _contour_sigma(g, r, o), "sig_i": _contour_sigma(g, r, h),
            "ls_o": _ls_variants(r, o), "ls_i": _ls_variants(r, h),
        })
    n = len(ids)
    out = [f"Data: {n} washers (ids {ids[0]}-{ids[-1]}); fit on ids {TRAIN.start}-{TRAIN.stop - 1}, "
           f"predict ids {TEST.start}-{TEST.stop - 1}.", ""]
    out.append(f"Both circles found by `measure_part` (pixel mode): **{both}/{n}**"
               + (f" (missing: {', '.join(map(str, missing))})" if missing else "") + ".")
    out.append("")
    naive = [dict(id=a, do=b, di=c, conc=d) for a, b, c, d in nrows]
    otsu = [dict(id=a, do=b, di=c, conc=d) for a, b, c, d in orows]
    res = {"ours": _evaluate(rows, cmm), f"naive (grey {NAIVE_LEVEL})": _evaluate(naive, cmm),
           "naive (Otsu, grey " + "-".join(sorted({f"{v:.0f}" for v in otsu_lv})) + ")": _evaluate(otsu, cmm)}
    hdr = ["method", "scale um/px", "edge bias px", "outer RMS um", "outer worst um", "inner RMS um",
           "inner worst um", "pooled RMS um", "pooled worst um", "concentricity r (35)", "r (test)"]
    tab = []
    for name, e in res.items():
        tab.append([name if name != "ours" else "**ours**", f"{e['s'] * 1e3:.4f}", f"{e['b']:+.3f}",
                    f"{e['outer_rms']:.2f}", f"{e['outer_worst']:.1f}", f"{e['inner_rms']:.2f}", f"{e['inner_worst']:.1f}",
                    f"{e['all_rms']:.2f}", f"{e['all_worst']:.1f}", f"{e['corr']:.3f}", f"{e['corr_test']:.3f}"])
    out.append(md_table(hdr, tab))
    out.append("")
    out.extend(_diagnosis(rows, naive, otsu, otsu_lv, res, cmm))
    out.append("")
    # are the inner errors the fit's or the part's?  (the two methods disagree far less
    # than either disagrees with the CMM when the difference is in the part/reference)
    eo, en = res["ours"], res[f"naive (grey {NAIVE_LEVEL})"]
    common = np.intersect1d(eo["ids"][eo["test"]], en["ids"][en["test"]])
    if len(common):
        a = eo["ei"][np.isin(eo["ids"][eo["test"]], common)]
        c = en["ei"][np.isin(en["ids"][en["test"]], common)]
        out.append(f"Inner-diameter errors, ours vs naive on the same {len(common)} test washers: correlation "
                   f"{np.corrcoef(a, c)[0, 1]:.3f}, RMS of their difference {np.sqrt(np.mean((a - c) ** 2)):.2f} um "
                   f"(against {eo['inner_rms']:.2f} / {en['inner_rms']:.2f} um to the CMM).")
        worst = sorted(zip(common, a, c), key=lambda t: -abs(t[1]))[:5]
        out.append("Largest inner errors (id: ours / naive, um): " + ", ".join(f"{k}: {x:+.1f} / {y:+.1f}" for k, x, y in worst) + ".")
        # the inner error against the threshold level (naive method, one scale + bias each)
        lv_txt = []
        for j, lv in enumerate(LEVELS):
            L = [t for t in levels]
            idl = np.array([t[0] for t in L])
            do_ = np.array([t[1 + j][0] for t in L])
            di_ = np.array([t[1 + j][1] for t in L])
            tr, te = (idl >= TRAIN.start) & (idl < TRAIN.stop), (idl >= TEST.start) & (idl < TEST.stop)
            Do_ = np.array([cmm[k]["outer_d_mm"] for k in idl])
            Di_ = np.array([cmm[k]["inner_d_mm"] for k in idl])
            s_, b_ = _fit_scale_bias(do_, di_, Do_, Di_, tr)
            e_ = _errors(do_, di_, Do_, Di_, s_, b_, te)
            ours_ei = eo["ei"][np.isin(eo["ids"][eo["test"]], idl[te])]
            # a washer whose hole the level's contour reads > 0.5 px off ours (beyond the
            # level's common shift) has a dust speck joined to the contour at that level
            ours_di = np.array([next(x["di"] for x in rows if x["id"] == k) for k in idl])
            dv = di_ - ours_di
            dusty = np.abs(dv - np.median(dv)) > 0.5
            clean = ~dusty[te]
            lv_txt.append(f"{lv}: inner RMS {e_['inner_rms']:.2f} um, outer {e_['outer_rms']:.2f} um, inner errors' "
                          f"correlation with ours {np.corrcoef(e_['ei'], ours_ei)[0, 1]:.3f}"
                          + (f" ({np.corrcoef(e_['ei'][clean], ours_ei[clean])[0, 1]:.3f} without washer(s) "
                             f"{', '.join(str(k) for k in idl[dusty])}, where a dust speck joins the hole's contour at "
                             "this level)" if dusty.any() else ""))
        out.append("Naive threshold at fixed grey levels (scale and bias fitted for each): " + "; ".join(lv_txt)
                   + ". The inner error does not follow the grey level: it is not the edge's level.")
        # do our two-point diameter ranges and the CMM's [min, max] overlap at all?
        sc, bb = eo["s"], eo["b"]
        apart = {"inner": [], "outer": []}
        for x in rows:
            k = x["id"]
            for side, key, sg in (("inner", "two_i", -1), ("outer", "two_o", 1)):
                lo, hi = (sc * (v + sg * 2 * bb) for v in x[key])
                clo, chi = cmm[k][f"{side}_d_min_mm"], cmm[k][f"{side}_d_max_mm"]
                if hi < clo or lo > chi:
                    apart[side].append(f"{k} ({(lo - clo) * 1e3:+.0f} / {(hi - chi) * 1e3:+.0f} um)")
        out.append("Washers whose whole range of two-point diameters (ours, 2-degree sectors) lies outside the CMM's "
                   f"[min, max]: inner {len(apart['inner'])}/{len(rows)}"
                   + (f" ({', '.join(apart['inner'])}: ours min / max minus the CMM's)" if apart["inner"] else "")
                   + f", outer {len(apart['outer'])}/{len(rows)}"
                   + (f" ({', '.join(apart['outer'])})" if apart["outer"] else "") + ".")
        # a grey rim (a wall or a burr seen from below) would show in the hole's edge
        # profile against the outer edge's of the same washer
        dif = np.array([x["prof_i"] - x["prof_o"] for x in rows])
        step = float(np.median([x["prof_o"][0] - x["prof_o"][-1] for x in rows]))
        ei_all = np.array([(res["ours"]["s"] * (x["di"] - 2 * res["ours"]["b"]) - cmm[x["id"]]["inner_d_mm"]) * 1e3
                           for x in rows])
        cr = [np.corrcoef(dif[:, j], ei_all)[0, 1] if dif[:, j].std() > 0 else 0.0 for j in range(len(PROFILE_S))]
        j = int(np.argmax(np.abs(dif.mean(axis=0))))
        out.append(f"Edge profiles, hole minus outer edge of the same washer (medians along each edge, -4 to +6 px "
                   f"from the edge, + into the material; the step is {step:.0f} grey): the largest mean difference is "
                   f"{dif.mean(axis=0)[j]:+.2f} grey at {PROFILE_S[j]:+.1f} px (washer-to-washer SD "
                   f"{dif[:, j].std():.2f}); in the material band +1..+3 px at most "
                   f"{np.abs(dif.mean(axis=0)[(PROFILE_S >= 1) & (PROFILE_S <= 3)]).max():.2f} grey; correlation of "
                   f"the difference with the inner error at most {max(np.abs(cr)):.2f}. No grey rim: a wall or burr "
                   "seen inside the hole's silhouette at even 3 % of the step would add ~7 grey there.")
        eo_all = np.array([(res["ours"]["s"] * (x["do"] + 2 * res["ours"]["b"]) - cmm[x["id"]]["outer_d_mm"]) * 1e3
                           for x in rows])
        si, so = np.array([x["sig_i"] for x in rows]), np.array([x["sig_o"] for x in rows])
        out.append(f"The only trace of it in the image: the blur sigma fitted on each contour alone (median {np.median(si):.3f} px on "
                   f"holes, {np.median(so):.3f} px on outer edges) correlates with the diameter error over the {len(rows)} "
                   f"washers: {np.corrcoef(si, ei_all)[0, 1]:+.2f} on holes, {np.corrcoef(so, eo_all)[0, 1]:+.2f} on outer "
                   "edges (a broader edge reads the edge further into the material).")
        out.append("")
    out.append(f"Timing (`measure_part` `timings_ms['features']`, {len(feat_ms)} runs): median **{statistics.median(feat_ms):.1f} ms**, "
               f"bare `cv2.Canny` on the same image {statistics.median(canny_ms):.1f} ms; features / Canny: median "
               f"**{statistics.median(ratios):.2f}x** (max {max(ratios):.2f}x).")
    fc = np.array(cpu)
    out.append(f"CPU time of the same fits (`segment_contour` on every contour of every part, as the stage calls it; "
               f"`time.process_time`, {len(fc)} runs): median **{np.median(fc[:, 0]):.1f} ms** (90th percentile "
               f"{np.percentile(fc[:, 0], 90):.1f} ms, max {fc[:, 0].max():.1f} ms), bare `cv2.Canny` "
               f"{np.median(fc[:, 1]):.1f} ms CPU; ratio median **{np.median(fc[:, 0] / fc[:, 1]):.2f}x**.")
    if args.plate_runs > 0:
        out.append(_plate_timing(args.plate_runs))
    out.append("")
    # roundness and defects per washer
    s = res["ours"]["s"] * 1e3
    rt = []
    for x in rows:
        k = x["id"]
        kinds = lambda ds: "/".join(f"{sum(d['kind'] == t for d in ds)}" for t in ("burr", "nick", "speck"))  # noqa: E731
        big = lambda ds: max((d["depth_px"] for d in ds), default=0.0) * s  # noqa: E731
        rt.append([k, f"{cmm[k]['inner_roundness_mm'] * 1e3:.1f}", f"{x['rnd_i'] * s:.1f}", f"{x['raw_i'] * s:.1f}",
                   f"{cmm[k]['outer_roundness_mm'] * 1e3:.1f}", f"{x['rnd_o'] * s:.1f}", f"{x['raw_o'] * s:.1f}",
                   kinds(x["def_i"]), f"{big(x['def_i']):.0f}", kinds(x["def_o"]), f"{big(x['def_o']):.0f}"])
    ci = np.corrcoef([cmm[x["id"]]["inner_roundness_mm"] for x in rows], [x["rnd_i"] for x in rows])[0, 1]
    co = np.corrcoef([cmm[x["id"]]["outer_roundness_mm"] for x in rows], [x["rnd_o"] for x in rows])[0, 1]
    out.append(f"Roundness (um; ours with the fitted scale: 'filtered' = the inliers' 15 UPR profile peak to valley, "
               f"'raw' = the inliers' residuals peak to valley, edge noise included). Correlation with the CMM: "
               f"inner {ci:.2f}, outer {co:.2f}. Defects: counts burr/nick/speck and the deepest (um).")
    out.append("")
    out.append(md_table(["id", "CMM inner", "ours inner filtered", "raw", "CMM outer", "ours outer filtered", "raw",
                         "inner defects b/n/s", "deepest", "outer defects b/n/s", "deepest"], rt))
    write_section("real", "Real backlit washers (CMM reference)", "\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
