"""Calibration benchmark: [Zhang2020]'s coded-target simulations and a full synthetic
calibration (circle grid and coded board) against the simulator's exact truth.

Part A reproduces [Zhang2020], sec. 3.2 with its own parameters: f/dx = f/dy = 800,
u0 = v0 = 400, T = [0, 0, 800] mm, the target at the world origin (so its centre
projects to (400, 400) exactly), images rendered at 8x (6400 px) by point sampling,
blurred by a Gaussian of sigma 7.5 (fine) px and block-averaged 8x8 down to 800 x 800.
(The paper's 511x511 kernel is truncated here at +-5 sigma = 77 taps: the weights beyond
are below 1e-6.) Noise (Fig. 7) is Gaussian with the paper's sigma read as a fraction
of the 8-bit full scale (0.05 -> 12.75 grey levels); images are quantised to 8 bits.
Only the area around the target is rendered. The error is the distance of the centre
to (400, 400); with noise, the maximum over 20 noise draws as in the paper.

Part B renders >= 12 poses of a 7x7 circle grid and of a ring-coded board with the
station simulator (``sheetgauge.sim``: 3296 x 2472, 28 mm lens like [Geng2016], 1 grey
level of read noise), calibrates, and compares with the truth.

Part C renders printed grids on a cluttered, dimly and unevenly lit bench (640 x 480,
blur, noise, partly out of view) and sets SheetGauge beside plain OpenCV: the images
in which each finds the grid, and the cameras (fx, fy, cx, cy, distortion, camera
height) each gets, against the truth, on the images both found and on its own. Every
set is drawn several times (other poses, clutter and noise): from one draw of 12 small
views the principal point is a coin toss, so the components are compared by their mean
|error| over the draws.
Part D: the small coded board's centres at 55 degrees of tilt (radial-edge vs
bias-corrected ellipse centre).

Run: ``python benchmarks/bench_calibration.py`` (``--quick`` for a shorter run,
``--seeds=N`` for N extra noise draws of each coded-board calibration, default 3;
``--c-draws=N`` for N draws of every Part C set, default 8;
``--only-c`` / ``--only-d`` print one part without writing RESULTS.md; ``--only-cd``
reruns Parts C and D and keeps the stored Parts A and B, saying so).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import md_table, write_section  # noqa: E402

from sheetgauge.core.calibration import calibrate, detect_calibration_targets  # noqa: E402
from sheetgauge.core.targets.board import preferred_codes  # noqa: E402
from sheetgauge.core.targets.codes import code_bits, sector_index  # noqa: E402
from sheetgauge.core.targets.coded import detect_coded_targets  # noqa: E402

QUICK = "--quick" in sys.argv
# extra noise draws of the coded-board calibrations (same poses): bias or noise?
N_SEEDS = 0 if QUICK else int(next((a.split("=")[1] for a in sys.argv if a.startswith("--seeds=")), "3"))

# ------------------------------------------------------------------------------------
# Part A: [Zhang2020], sec. 3.2


def _rot(ax: float, ay: float, az: float) -> np.ndarray:
    R = lambda v: cv2.Rodrigues(np.asarray(v, dtype=np.float64))[0]  # noqa: E731
    return R([ax, 0, 0]) @ R([0, ay, 0]) @ R([0, 0, az])


def render_p001(R, rc, ri, ro, code, f=800.0, u0=400.0, v0=400.0, T=(0, 0, 800.0), up=8, sigma=7.5, grey=(20.0, 230.0)):
    """[Zhang2020]'s simulated image of one coded target at the world origin (float, 800x800)."""
    K = np.array([[f, 0, u0], [0, f, v0], [0, 0, 1]])
    H = K @ np.column_stack([R[:, 0], R[:, 1], np.asarray(T, float)])
    t = np.linspace(0, 2 * np.pi, 720)
    q = np.column_stack([ro * np.cos(t), ro * np.sin(t), np.ones_like(t)]) @ H.T
    q = q[:, :2] / q[:, 2:]
    pad = 6
    u_lo, v_lo = np.floor(q.min(0)).astype(int) - pad
    u_hi, v_hi = np.ceil(q.max(0)).astype(int) + pad
    nu, nv = u_hi - u_lo + 1, v_hi - v_lo + 1
    Hi = np.linalg.inv(H)
    bits = np.array(code_bits(code))
    fine = np.zeros((nv * up, nu * up), np.float32)
    uu = u_lo + (np.arange(nu * up) + 0.5) / up - 0.5  # fine pixel centres, coarse px units
    for r0 in range(0, nv * up, 512):
        vv = v_lo + (np.arange(r0, min(nv * up, r0 + 512)) + 0.5) / up - 0.5
        U, V = np.meshgrid(uu, vv)
        W = Hi[2, 0] * U + Hi[2, 1] * V + Hi[2, 2]
        X = (Hi[0, 0] * U + Hi[0, 1] * V + Hi[0, 2]) / W
        Y = (Hi[1, 0] * U + Hi[1, 1] * V + Hi[1, 2]) / W
        rr = np.hypot(X, Y)
        ins = (rr < rc) | ((rr >= ri) & (rr < ro) & bits[sector_index(np.arctan2(Y, X))])
        fine[r0 : r0 + len(vv)] = np.where(ins, grey[1], grey[0])
    k = 2 * int(np.ceil(5 * sigma)) + 1
    fine = cv2.GaussianBlur(fine, (k, k), sigma, borderType=cv2.BORDER_REPLICATE)
    low = fine.reshape(nv, up, nu, up).mean(axis=(1, 3))
    img = np.full((int(2 * v0), int(2 * u0)), grey[0], np.float32)
    a0, b0 = max(0, v_lo), max(0, u_lo)
    a1, b1 = min(img.shape[0], v_hi + 1), min(img.shape[1], u_hi + 1)
    img[a0:a1, b0:b1] = low[a0 - v_lo : a1 - v_lo, b0 - u_lo : b1 - u_lo]
    return img, np.array([u0, v0])


CODES = [297, 5, 21, 85, 341, 1365, 603, 925, 111, 1471, 43, 173, 747]


def _f(x: float) -> str:
    """4 decimals, or a dash where the estimate was not available."""
    return f"{x:.4f}" if np.isfinite(x) else "—"


def _measure(img_f: np.ndarray, true_c: np.ndarray, code: int, noise: float, draws: int, seed: int):
    """Max centre errors (radial, ellipse) over noise draws; decode success count."""
    rng = np.random.default_rng(seed)
    er, ee, ok, methods = [], [], 0, set()
    ec = []
    for _ in range(draws):
        im = img_f + (rng.normal(0, noise * 255.0, img_f.shape).astype(np.float32) if noise > 0 else 0)
        im8 = np.clip(np.rint(im), 0, 255).astype(np.uint8)
        res = detect_coded_targets(im8)
        good = [r for r in res if r.code == code]
        if len(res) == 1 and good:
            ok += 1
            r = good[0]
            methods.add(r.method)
            er.append(np.linalg.norm(np.array(r.center_px) - true_c))
            ee.append(np.linalg.norm(np.array(r.ellipse_center_px) - true_c))
            if r.concentric_center_px is not None:
                ec.append(np.linalg.norm(np.array(r.concentric_center_px) - true_c))
    _measure.last_concentric = max(ec) if ec else float("nan")
    return (max(er) if er else float("nan")), (max(ee) if ee else float("nan")), ok, methods


def part_a() -> tuple[str, dict]:
    lines = []
    summary = {}
    # Fig. 4: rotations 0.8 / 0.5 / 0.5 rad, radii 60/120/180 mm as printed in sec. 3.2
    t0 = time.time()
    img, c = render_p001(_rot(0.8, 0.5, 0.5), 20, 40, 80, 297)
    er, ee, ok, m = _measure(img, c, 297, 0.0, 1, 0)
    lines.append(
        "Fig. 4 case (rotation x 0.8, y 0.5, z 0.5 rad; radii 20/40/80 mm): radial "
        f"{er:.4f} px, ellipse {ee:.4f} px, decoded {ok}/1."
    )
    # Fig. 9: rotation about y
    rows = []
    thetas = np.round(np.arange(0, 1.2001, 0.1 if not QUICK else 0.3), 3)
    worst_rad_9, all_ok = 0.0, True
    for k, th in enumerate(thetas):
        code = CODES[k % len(CODES)]
        img, c = render_p001(_rot(0, th, 0), 20, 40, 80, code)
        er, ee, ok, m = _measure(img, c, code, 0.0, 1, k)
        all_ok &= ok == 1
        worst_rad_9 = max(worst_rad_9, er if np.isfinite(er) else 9.9)
        rows.append([f"{th:.1f}", code, f"{er:.4f}", f"{ee:.4f}", _f(_measure.last_concentric), "< 0.05", "grows with angle", f"{ok}/1", ",".join(sorted(m))])
    lines.append("\n### Fig. 9: centre error vs rotation about y (radii 20/40/80 mm, no noise)\n")
    lines.append(
        md_table(
            ["θ (rad)", "code", "radial (px)", "ellipse (px)", "concentric r² (px)", "paper radial", "paper ellipse", "decoded", "method"], rows
        )
    )
    summary["fig9_radial_max"] = worst_rad_9
    # Fig. 10: radius scaled, y 0.5 rad
    rows = []
    radii = np.arange(10, 60.01, 5 if not QUICK else 25)
    worst_rad_10 = 0.0
    for k, r in enumerate(radii):
        code = CODES[(k + 3) % len(CODES)]
        img, c = render_p001(_rot(0, 0.5, 0), r, 2 * r, 4 * r, code)
        er, ee, ok, m = _measure(img, c, code, 0.0, 1, 100 + k)
        all_ok &= ok == 1
        if r >= 15:
            worst_rad_10 = max(worst_rad_10, er if np.isfinite(er) else 9.9)
        rows.append([f"{r:.0f}", code, f"{er:.4f}", f"{ee:.4f}", _f(_measure.last_concentric), "≈ 0.1" if r == 10 else "< 0.05", "grows with radius", f"{ok}/1"])
    lines.append("\n### Fig. 10: centre error vs central radius r (ring 2r–4r, y 0.5 rad, no noise)\n")
    lines.append(md_table(["r (mm)", "code", "radial (px)", "ellipse (px)", "concentric r² (px)", "paper radial", "paper ellipse", "decoded"], rows))
    summary["fig10_radial_max_r15"] = worst_rad_10
    # Fig. 7: noise
    rows = []
    noises = np.round(np.arange(0, 0.0501, 0.01 if not QUICK else 0.025), 4)
    draws = 20 if not QUICK else 5
    img, c = render_p001(_rot(0, 0.5, 0), 20, 40, 80, 297)
    img6, c6 = render_p001(_rot(0, 0.5, 0), 20, 40, 80, 1365)
    worst7 = {}
    n_ok, n_all = 0, 0
    for k, s in enumerate(noises):
        nd = draws if s > 0 else 1
        er, ee, ok, m = _measure(img, c, 297, float(s), nd, 200 + k)
        conc = _measure.last_concentric
        er6, _, ok6, _ = _measure(img6, c6, 1365, float(s), nd, 300 + k)
        n_ok += ok + ok6
        n_all += 2 * nd
        worst7[float(s)] = er
        rows.append(
            [f"{s:.3f}", f"{s * 255:.2f}", f"{er:.4f}", f"{er6:.4f}", f"{ee:.4f}", _f(conc), "< 0.1 (at 0.05)" if s == 0.05 else "rises with noise", f"{ok + ok6}/{2 * nd}"]
        )
    lines.append(
        f"\n### Fig. 7: centre error vs noise (radii 20/40/80 mm, y 0.5 rad; maximum over {draws} draws)\n"
    )
    lines.append(
        md_table(
            ["noise σ (full scale)", "σ (grey levels)", "radial max, code 297 (8 edges) (px)", "radial max, code 1365 (12 edges) (px)", "ellipse max (px)", "concentric r² max, code 297 (px)", "paper radial", "decoded"],
            rows,
        )
    )
    lines.append(
        "\nThe radial centre's noise error is set by the edge length and the number of radial edges (the paper does not "
        "say which code its Fig. 7 used); it shows no bias under noise (mean over 30 draws at σ = 0.02: < 0.005 px). "
        "'concentric r²' (beyond the paper) extrapolates the centres of the ellipses fitted to the central circle and "
        "to the ring's inner and outer boundary arcs to radius 0 (the ellipse-centre offset grows as r² to first order); "
        "'—' where a ring boundary could not be fitted (too few bright arc points, or its size off by > 20 % from the "
        "central ellipse's scaled one under strong perspective)."
    )
    summary["fig7_worst"] = worst7
    summary["all_decoded"] = bool(all_ok) and n_ok == n_all
    lines.append(
        f"\nEvery code decoded: {'yes' if summary['all_decoded'] else 'NO'} (Fig. 9/10 cases and {n_ok}/{n_all} noisy draws). "
        f"Goal radial ≤ 0.02 px where the paper reports 0.05 px: Fig. 9 max {worst_rad_9:.4f} px, "
        f"Fig. 10 (r ≥ 15 mm) max {worst_rad_10:.4f} px. Part A took {time.time() - t0:.0f} s."
    )
    lines.append(
        "\nThe paper gives its Figs. 5, 7, 9 and 10 only as plots; the columns 'paper' quote the values its "
        "text states (radial always within 0.05 px in Fig. 9 and for r ≥ 15 mm in Fig. 10, ≈ 0.1 px at r = 10 mm, "
        "within 0.1 px at noise 0.05 in Fig. 7; the ellipse error grows with angle and radius)."
    )
    return "\n".join(lines), summary


# ------------------------------------------------------------------------------------
# Part B: full synthetic calibration with the station simulator


def _poses(plane, target, n: int, rng: np.random.Generator, spread=(330.0, 230.0)):
    from sheetgauge.sim.targets import target_pose

    out = []
    xs = np.linspace(-spread[0], spread[0], 4)
    ys = np.linspace(-spread[1], spread[1], 3)
    tilts = [25, 40, 50, 35, 45, 30, 55, 20, 42, 33, 48, 38, 28, 52]
    for k in range(n):
        cx = xs[k % 4] + rng.uniform(-20, 20)
        cy = ys[(k // 4) % 3] + rng.uniform(-20, 20)
        # tilt so that the target's near edge comes toward the image centre
        axis = float(np.degrees(np.arctan2(cx, -cy))) + rng.uniform(-25, 25)
        out.append(
            target_pose(
                plane,
                target,
                center_xy_mm=(cx, cy),
                rotation_deg=float(rng.uniform(-30, 30)),
                tilt_deg=float(tilts[k % len(tilts)]),
                tilt_axis_deg=axis,
                lift_mm=float(rng.uniform(20, 120)),
            )
        )
    return out


def _match(points_px: np.ndarray, truth_px: np.ndarray) -> np.ndarray:
    d, _ = cKDTree(truth_px).query(points_px)
    return d


def _dist_field_error(cam_est, cam_true) -> float:
    """Max over the image of the difference between the two lenses' distortion, in px
    (ideal normalised points mapped by each model, same intrinsics as the truth)."""
    w, h = cam_true.image_size
    u, v = np.meshgrid(np.linspace(0, w - 1, 33), np.linspace(0, h - 1, 25))
    uv = np.column_stack([u.ravel(), v.ravel()])
    xy = cam_true.undistort_normalized(uv)
    a = cam_true.normalized_to_pixels(xy)
    from sheetgauge.core.camera import CameraModel

    b = CameraModel(cam_true.camera_matrix, cam_est.dist_coeffs, cam_true.image_size).normalized_to_pixels(xy)
    return float(np.max(np.linalg.norm(a - b, axis=1)))


def part_b() -> tuple[str, dict]:
    from sheetgauge.sim.sensor import Sensor
    from sheetgauge.sim.station import default_camera, default_plane
    from sheetgauge.sim.targets import circle_grid_target, coded_board_target, render_target, target_pose

    cam = default_camera()
    plane = default_plane()
    sensor = Sensor(read_noise_dn=1.0)
    rng = np.random.default_rng(7)
    n_poses = 12 if not QUICK else 6
    lines = []
    summary = {}
    targets = [
        ("7×7 circle grid (pitch 40, Ø 20 mm, plate 3 mm)", circle_grid_target(7, 7, 40.0, 20.0, plate_thickness_mm=3.0)),
        (
            "coded board 5×7 (pitch 50 mm, radii 5/10/20 mm, plate 2 mm)",
            coded_board_target(
                5, 7, 50.0, codes=preferred_codes(35), center_radius_mm=5.0, ring_inner_radius_mm=10.0,
                ring_outer_radius_mm=20.0, plate_thickness_mm=2.0,
            ),
        ),
        (
            "coded board 7×9 (pitch 50 mm, radii 5/10/20 mm, plate 2 mm)",
            coded_board_target(
                7, 9, 50.0, codes=preferred_codes(63), center_radius_mm=5.0, ring_inner_radius_mm=10.0,
                ring_outer_radius_mm=20.0, plate_thickness_mm=2.0,
            ),
        ),
    ]
    if QUICK:
        targets = targets[:2]
    for label, tgt in targets:
        t0 = time.time()
        if "7×9" in label:
            rng = np.random.default_rng(7)  # the same poses as the 5×7 board
            _poses(plane, targets[0][1], n_poses, rng)
        poses = _poses(plane, tgt, n_poses, rng)
        imgs, truths = [], []
        for k, p in enumerate(poses):
            im, tr = render_target(cam, tgt, p, sensor=sensor, seed=1000 + k)
            imgs.append((f"pose{k:02d}", im))
            truths.append(tr)
        flat = target_pose(plane, tgt, center_xy_mm=(15.0, -10.0), rotation_deg=4.0)
        pim, ptr = render_target(cam, tgt, flat, sensor=sensor, seed=999)
        t_render = time.time() - t0
        tdict = tgt.to_dict()
        t1 = time.time()
        det = detect_calibration_targets(imgs, tdict, pim)
        t_det = time.time() - t1
        res = calibrate(imgs, tdict, pim, detections=det)
        t_cal = time.time() - t1
        variants = [("ellipse centres, bias removed (default)", res)]
        if tdict["type"] == "coded_targets":
            variants.append(("radial-edge centres ([Zhang2020])", calibrate(imgs, tdict, pim, coded_centers="radial", detections=det)))
        variants.append(("ellipse centres, no correction", calibrate(imgs, tdict, pim, correct_center_bias=False, detections=det)))
        rows = []
        for name, r in variants:
            K, K0 = r.camera.camera_matrix, cam.camera_matrix
            fe = 100 * (K[0, 0] - K0[0, 0]) / K0[0, 0]
            fe2 = 100 * (K[1, 1] - K0[1, 1]) / K0[1, 1]
            pp = K[:2, 2] - K0[:2, 2]
            dh = r.plane.camera_height_mm - plane.camera_height_mm
            # centres vs true projected centres (all images incl. the plane image)
            errs = []
            raw = []
            by_name = {rep.name: rep for rep in r.per_image}
            for (nm, _), tr in zip(imgs, truths):
                if nm not in by_name:
                    continue
                tp = np.array([q.center_px for q in tr.points])
                errs.append(_match(by_name[nm].points_px, tp))
            errs.append(_match(r.plane_image.points_px, np.array([q.center_px for q in ptr.points])))
            e = np.concatenate(errs)
            rows.append(
                [
                    name,
                    f"{fe:+.5f} / {fe2:+.5f}",
                    f"{pp[0]:+.3f}, {pp[1]:+.3f}",
                    f"{_dist_field_error(r.camera, cam):.3f}",
                    f"{dh:+.4f}",
                    f"{e.max():.4f} / {e.mean():.4f}",
                    f"{r.mean_reprojection_px:.4f}",
                    f"{r.rms_reprojection_px:.4f}",
                    f"{len(r.per_image)}/{len(imgs)}",
                ]
            )
            if r is res:
                summary[label] = dict(
                    f_err_pct=max(abs(fe), abs(fe2)), height_err_mm=abs(dh), centre_max_px=float(e.max()), mean_reproj=r.mean_reprojection_px
                )
        lines.append(f"\n### {label}: {len(imgs)} poses + plane image, 3296×2472, 28 mm lens, 1 grey level noise\n")
        lines.append(
            md_table(
                [
                    "centres",
                    "fx / fy error (%)",
                    "principal point error (px)",
                    "max distortion-field error (px)",
                    "camera height error (mm)",
                    "centre vs true projection max / mean (px)",
                    "mean reproj. (px)",
                    "RMS reproj. (px)",
                    "images used",
                ],
                rows,
            )
        )
        cc = res.center_correction
        sd = res.std_intrinsics
        lines.append(
            f"\nTruth: fx = fy = {cam.fx:.3f} px, principal point ({cam.principal_point_px[0]:.2f}, {cam.principal_point_px[1]:.2f}), "
            f"dist {[float(x) for x in np.round(cam.dist_coeffs, 6)]}, camera height {plane.camera_height_mm:.4f} mm. "
            f"Estimated dist {[float(x) for x in np.round(res.camera.dist_coeffs, 6)]}; std devs (bundle Jacobian) fx {sd['fx']:.3f} px ({100 * sd['fx'] / cam.fx:.5f} %), cx {sd['cx']:.3f} px, k1 {sd['k1']:.2e}. "
            f"Distortion model: {', '.join(f['coefficient'] + ' fixed at 0 (' + f['reason'] + ')' for f in res.fixed_distortion) or 'all five coefficients free'}. "
            f"Centre correction: mean {cc['mean_correction_px']:.4f} px, max {cc['max_correction_px']:.4f} px, "
            f"changed fx by {cc['fx_change_percent']:+.5f} % and the camera height by {cc['camera_height_change_mm']:+.4f} mm, "
            f"RMS {cc['rms_reprojection_before_px']:.4f} -> {cc['rms_reprojection_after_px']:.4f} px "
            f"({cc['iterations']} iterations). Render {t_render:.0f} s, detection {t_det:.0f} s, calibration incl. detection {t_cal:.0f} s. Rejected: "
            f"{[r['name'] + ': ' + r['reason'] for r in res.rejected_images] or 'none'}."
        )
        if tdict["type"] == "coded_targets" and N_SEEDS > 0:
            # bias or noise? the same poses with other noise draws
            draws = [(100 * (res.camera.fx - cam.fx) / cam.fx, res.plane.camera_height_mm - plane.camera_height_mm)]
            for s_ in range(1, N_SEEDS + 1):
                ims = [(f"pose{k:02d}", render_target(cam, tgt, p, sensor=sensor, seed=1000 + k + 7919 * s_)[0]) for k, p in enumerate(poses)]
                pm = render_target(cam, tgt, flat, sensor=sensor, seed=999 + 7919 * s_)[0]
                rr = calibrate(ims, tdict, pm)
                draws.append((100 * (rr.camera.fx - cam.fx) / cam.fx, rr.plane.camera_height_mm - plane.camera_height_mm))
            fxs = np.array([d[0] for d in draws])
            dhs = np.array([d[1] for d in draws])
            lines.append(
                f"\nNoise draws (same poses, {len(draws)} noise seeds): fx error {', '.join(f'{v:+.5f}' for v in fxs)} % "
                f"(mean {fxs.mean():+.5f} %, sd {fxs.std(ddof=1):.5f} %; Jacobian std {100 * sd['fx'] / cam.fx:.5f} %), "
                f"camera height error {', '.join(f'{v:+.4f}' for v in dhs)} mm (mean {dhs.mean():+.4f}, sd {dhs.std(ddof=1):.4f} mm)."
            )
            summary[label].update(fx_draws=fxs.tolist(), dh_draws=dhs.tolist())
    lines.append(
        "\nGoals at 1 grey level: focal length within 0.003 %, camera height within 0.02 mm, every centre within "
        "0.02 px of its true projection, mean reprojection error ≤ 0.02 px."
    )
    return "\n".join(lines), summary


# ------------------------------------------------------------------------------------
# Part C: real-photograph conditions, SheetGauge against plain OpenCV


def _clutter_sets():
    from sheetgauge.sim.targets import circle_grid_target

    return [
        ("10×10 modified grid (25.4 mm, Ø 10 mm, origin Ø 16 mm), black on white", circle_grid_target(10, 10, 25.4, 10.0, origin_diameter_mm=16.0), False),
        ("10×10 modified grid (25.4 mm, Ø 10 mm, origin Ø 16 mm), white on black", circle_grid_target(10, 10, 25.4, 10.0, origin_diameter_mm=16.0), True),
        ("7×7 symmetric grid (30 mm, Ø 12 mm), black on white", circle_grid_target(7, 7, 30.0, 12.0), False),
        ("4×11 asymmetric grid (20 mm, Ø 12 mm), black on white", circle_grid_target(11, 4, 20.0, 12.0, layout="asymmetric"), False),
    ]


def _opencv_grid(img: np.ndarray, tgt, bright: bool):
    """Plain OpenCV as a user would call it: the default blob detector, the layout's
    flag, the image inverted for white dots (OpenCV looks for dark blobs)."""
    g = cv2.bitwise_not(img) if bright else img
    flag = cv2.CALIB_CB_ASYMMETRIC_GRID if tgt.layout == "asymmetric" else cv2.CALIB_CB_SYMMETRIC_GRID
    ok, c = cv2.findCirclesGrid(g, (tgt.cols, tgt.rows), flags=flag)
    return c.reshape(-1, 2).astype(np.float64) if ok else None


def _height_of(rvec, tvec) -> float:
    R = cv2.Rodrigues(np.asarray(rvec, float))[0]
    return float(abs(R[:, 2] @ np.asarray(tvec, float).ravel()))


def part_c() -> tuple[str, dict]:
    """Simulated photographs of printed grids among clutter, ``C_DRAWS`` independent
    draws of each set (poses, clutter, light and noise): the images in which OpenCV
    finds the grid and those in which SheetGauge does, and the cameras each gets against
    the truth: OpenCV's ``calibrateCamera`` and SheetGauge's ``calibrate`` on the images
    where both found the whole grid (the same views, each with its own centres), and each
    on its own images. One draw's comparison of a poorly determined component (the
    principal point from 12 small views) is a coin toss; the mean |error| over the draws
    per component is what is compared."""
    from sheetgauge.core.camera import CameraModel, PlanePose
    from sheetgauge.sim.sensor import Sensor

    cam = CameraModel.from_focal(6.0, 0.006, (640, 480), (-0.08, 0.05, 0.0, 0.0, 0.0), (322.7, 236.1))
    plane = PlanePose(np.array([0.01, -0.02, 0.0]), np.array([0.0, 0.0, 1000.0]))
    sensor = Sensor(blur_sigma_px=1.3, read_noise_dn=2.5)
    n_img = 6 if QUICK else 15
    det_rows, cam_rows, own_rows, centre_rows, summary = [], [], [], [], {}
    t_sg, t_cv = [], []
    for label, tgt, bright in _clutter_sets():
        draws = [_c_draw(cam, plane, sensor, tgt, bright, n_img, s, t_sg, t_cv) for s in range(C_DRAWS)]
        short = label.split(" (")[0] + (" white on black" if bright else "")
        tot = lambda key: sum(d[key] for d in draws)  # noqa: E731
        ok = all(d["sg_whole"] >= d["cv_whole"] for d in draws)
        det_rows.append([label, f"{tot('n')} ({tot('in_view')} whole in view)", tot("cv_whole"), tot("sg_whole"),
                         f"{tot('sg_any')} ({tot('sg_used')} used)", "yes" if ok else "NO"])
        verdicts = _no_worse([d["cv_common"] for d in draws], [d["sg_common"] for d in draws])
        cam_rows += _mean_rows(short, f"the common images ({tot('n_common')} in {C_DRAWS} draws)",
                               [d["cv_common"] for d in draws], [d["sg_common"] for d in draws], verdicts)
        own_rows += _mean_rows(short, "its own images", [d["cv_own"] for d in draws], [d["sg_own"] for d in draws], None)
        centre_rows.append([short, _rms([e for d in draws for e in d["e_cv"]]), _rms([e for d in draws for e in d["e_sg"]])])
        summary[label] = dict(short=short, detection_ok=ok, no_worse=verdicts, draws=[{k: v for k, v in d.items() if not k.startswith("e_")} for d in draws])
    ok_all = all(v["detection_ok"] for v in summary.values())
    worse = [f"{v['short']}: {c}" for v in summary.values() for c, w in zip(_C_COMPONENTS, v["no_worse"]) if w.startswith("NO")]
    lines = [
        "\nSimulated photographs of printed grids on a cluttered bench (cables, a dark cushion, other dark and bright "
        "objects), uneven and dim light (level 0.35–0.8, ±25 % gradient), blur σ 1.3 px, 2.5 grey levels of noise, "
        "640×480, f = 1000 px, k1 −0.08, k2 0.05, board 1.0–0.75 m away and tilted 15–50°, some partly out of view; "
        f"{C_DRAWS} independent draws of every set ({n_img} images and a plane image each: other poses, clutter, light "
        "and noise; draw 0 is the single draw of earlier runs). "
        "'OpenCV': `cv2.findCirclesGrid` with its default blob detector (the image inverted for white dots). "
        "'SheetGauge': `detect_calibration_targets` (OpenCV-seeded grid detection, sub-pixel edge fit); a modified grid "
        "partly in view is still used (its origin dot identifies the dots).\n",
        md_table(["target set", "images", "OpenCV finds the whole grid", "SheetGauge finds the whole grid",
                  "SheetGauge finds the grid (whole or with its origin dot)", "SheetGauge ≥ OpenCV in every draw"], det_rows),
        f"\nSheetGauge ≥ OpenCV on every set: {'yes' if ok_all else 'NO'}. Detection CPU time per image (process time, "
        f"all threads): SheetGauge median {np.median(t_sg):.3f} s, `cv2.findCirclesGrid` median {np.median(t_cv):.4f} s "
        f"in the same loop (ratio {np.median(t_sg) / np.median(t_cv):.0f}×).\n",
        "\nThe cameras against the truth, from the same images: in each draw the views in which both found the whole "
        "grid, each with its own centres. OpenCV: `cv2.calibrateCamera` (5 distortion coefficients free), the height "
        "from `cv2.solvePnP` on its centres in the plane image; SheetGauge: `calibrate` (its distortion-model choice, "
        "the ellipse-centre bias removed). Each cell: the mean |error| over the draws (the per-draw errors in brackets). "
        "Distortion-field error: the largest difference over the image between the estimated and the true lens "
        "distortion (px). 'SheetGauge no worse': 'yes' where its mean |error| is at most OpenCV's; 'within noise' where "
        "it is larger by less than two standard errors of the per-draw differences of |error| (the draws cannot tell "
        "the two apart); 'NO' otherwise.\n",
        md_table(["target set", "camera from", *_C_COMPONENTS], cam_rows),
        f"\nSheetGauge's camera no worse than OpenCV's from the same images on every component: "
        f"{'yes' if not worse else 'NO (' + '; '.join(worse) + ')'}.\n",
        "\nEach on its own images (SheetGauge's include the views with part of a modified grid in view), mean |error| "
        "over the draws:\n",
        md_table(["target set", "camera from", *_C_COMPONENTS], own_rows),
        "\nCentres against the true projections, RMS over every dot each found in every draw (px): OpenCV's blob "
        "centres, SheetGauge's ellipse centres with the perspective bias removed (computed from the true pose).\n",
        md_table(["target set", "OpenCV (px)", "SheetGauge (px)"], centre_rows),
    ]
    summary["_speed"] = dict(sg_cpu_s=float(np.median(t_sg)), cv_cpu_s=float(np.median(t_cv)))
    return "\n".join(lines), summary


# Part C: independent draws of every target set (``--c-draws=N``).
C_DRAWS = int(next((a.split("=")[1] for a in sys.argv if a.startswith("--c-draws=")), "2" if QUICK else "8"))
_C_COMPONENTS = ("fx error (%)", "fy error (%)", "cx error (px)", "cy error (px)", "distortion-field error (px)",
                 "camera height error (mm)")


def _c_draw(cam, plane, sensor, tgt, bright, n_img, s, t_sg, t_cv) -> dict:
    """One draw of a Part C set: render, detect (both), calibrate (both); component
    errors as ``_cam_errors``, centre errors, counts. CPU times appended to t_sg, t_cv."""
    from dataclasses import replace

    from sheetgauge.core.calibration import CalibrationError, ellipse_center_bias
    from sheetgauge.sim.targets import Clutter, render_target, target_pose

    rng = np.random.default_rng(11 + s)  # draw 0: the poses of earlier single-draw runs
    off = 1000 * s
    imgs, truths = [], []
    for k in range(n_img):
        pose = target_pose(plane, tgt, center_xy_mm=(rng.uniform(-150, 150), rng.uniform(-110, 110)),
                           rotation_deg=float(rng.uniform(-40, 40)), tilt_deg=float(rng.uniform(15, 50)),
                           tilt_axis_deg=float(rng.uniform(0, 180)), lift_mm=float(rng.uniform(0, 250)))
        im, tr = render_target(cam, tgt, pose, sensor=sensor, seed=100 + k + off,
                               clutter=Clutter(seed=k + off, level=float(rng.uniform(0.35, 0.8))), bright_dots=bright)
        imgs.append((f"img{k:02d}", im))
        truths.append(tr)
    flat = target_pose(plane, tgt, center_xy_mm=(10.0, -5.0), rotation_deg=3.0)
    pim, _ = render_target(cam, tgt, flat, sensor=sensor, seed=99 + off, clutter=Clutter(seed=99 + off), bright_dots=bright)
    n_all = tgt.rows * tgt.cols
    spec_json = {**tgt.to_dict(), "polarity": "bright" if bright else "dark"}
    obj = np.column_stack([tgt.object_points_mm(), np.zeros(n_all)]).astype(np.float32)
    cv_pts = {}
    for nm, im in imgs:
        t0 = time.process_time()
        c = _opencv_grid(im, tgt, bright)
        t_cv.append(time.process_time() - t0)
        if c is not None:
            cv_pts[nm] = c
    cv_plane = _opencv_grid(pim, tgt, bright)
    t0 = time.process_time()
    det = detect_calibration_targets(imgs, spec_json, pim)
    t_sg.append((time.process_time() - t0) / (len(imgs) + 1))
    sg_whole = [o.name for o in det.views if len(o.object_mm) == n_all]
    # centres against the true projections: each dot paired with the nearest true ellipse
    # centre (a grid is labelled up to its symmetry), the bias from the true pose there
    by_tr = {nm: tr for (nm, _), tr in zip(imgs, truths)}
    e_sg, e_cv = [], []
    for o in det.views:
        tr = by_tr[o.name]
        tp = np.array([q.center_px for q in tr.points])
        j = cKDTree(np.array([q.ellipse_center_px for q in tr.points])).query(o.measured_px)[1]
        xy = np.array([tr.points[i].xy_mm for i in j])
        bias = ellipse_center_bias(cam, np.array(tr.pattern_rvec), np.array(tr.pattern_tvec), xy, tgt.radii_mm()[j])
        e_sg.append(np.linalg.norm(o.measured_px - bias - tp[j], axis=1))
    for nm, c in cv_pts.items():
        e_cv.append(_match(c, np.array([q.center_px for q in by_tr[nm].points])))

    def cv_cam(names):
        if len(names) < 3:
            return None
        _, K, D, _, _ = cv2.calibrateCamera([obj] * len(names), [cv_pts[n].astype(np.float32) for n in names], cam.image_size, None, None)
        h = np.nan
        if cv_plane is not None:
            _, rv, tv = cv2.solvePnP(obj, cv_plane, K, D)
            h = _height_of(rv, tv)
        return _cam_errors(K, D, h, cam, plane)

    def sg_cam(names):
        keep = [o for o in det.views if o.name in names]
        if len(keep) < 3:
            return None, 0
        try:
            r = calibrate([], spec_json, pim, detections=replace(det, views=tuple(keep)))
        except CalibrationError as exc:
            print(tgt.rows, tgt.cols, "draw", s, "SheetGauge calibration failed:", exc, flush=True)
            return None, 0
        return _cam_errors(r.camera.camera_matrix, r.camera.dist_coeffs, r.plane.camera_height_mm, cam, plane), len(r.per_image)

    common = [nm for nm in cv_pts if nm in sg_whole]
    sg_own, n_used = sg_cam([o.name for o in det.views])
    return dict(n=n_img, in_view=sum(all(p.in_image for p in tr.points) for tr in truths), cv_whole=len(cv_pts),
                sg_whole=len(sg_whole), sg_any=len(det.views), sg_used=n_used, n_common=len(common),
                cv_common=cv_cam(common), sg_common=sg_cam(common)[0], cv_own=cv_cam(list(cv_pts)), sg_own=sg_own,
                e_sg=e_sg, e_cv=e_cv)


def _cam_errors(K, D, height, cam, plane) -> list[float]:
    """Signed errors in the order of ``_C_COMPONENTS`` (the distortion field's is a maximum)."""
    from sheetgauge.core.camera import CameraModel

    est = CameraModel(np.asarray(K, float), np.asarray(D, float).ravel()[:5], cam.image_size)
    K0 = cam.camera_matrix
    return [100 * (K[0, 0] - K0[0, 0]) / K0[0, 0], 100 * (K[1, 1] - K0[1, 1]) / K0[1, 1], K[0, 2] - K0[0, 2],
            K[1, 2] - K0[1, 2], _dist_field_error(est, cam), height - plane.camera_height_mm]


_C_FORMATS = ("{:.3f}", "{:.3f}", "{:.2f}", "{:.2f}", "{:.3f}", "{:.2f}")


def _no_worse(cv: list, sg: list) -> list[str]:
    """Per component: is SheetGauge's mean |error| over the draws at most OpenCV's
    ('yes'), larger by less than two standard errors of the paired differences of
    |error| ('within noise'), or larger ('NO')? Draws where either failed, or a
    component is not finite (no plane-image height), are left out of it."""
    pairs = [(c, s) for c, s in zip(cv, sg) if c is not None and s is not None]
    if not pairs:
        return ["—"] * len(_C_COMPONENTS)
    C = np.abs(np.array([p[0] for p in pairs], float))
    S = np.abs(np.array([p[1] for p in pairs], float))
    out = []
    for k in range(C.shape[1]):
        d = (S[:, k] - C[:, k])[np.isfinite(S[:, k] - C[:, k])]  # per component: a draw without a height drops only that
        if not len(d):
            out.append("—")
            continue
        se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else np.inf
        out.append("yes" if d.mean() <= 0 else ("within noise" if d.mean() < 2 * se else "NO"))
    return out


def _mean_rows(short: str, which: str, cv: list, sg: list, verdicts: list[str] | None) -> list[list[str]]:
    def cells(errs):
        ok = [e for e in errs if e is not None]
        if not ok:
            return ["—"] * len(_C_COMPONENTS)
        A = np.array(ok)
        return [f"{fmt.format(np.nanmean(np.abs(A[:, k])))} ({', '.join(fmt.format(v) if np.isfinite(v) else '—' for v in A[:, k])})"
                for k, fmt in enumerate(_C_FORMATS)]

    rows = [[short, f"OpenCV, {which}", *cells(cv)], [short, f"SheetGauge, {which}", *cells(sg)]]
    if verdicts is not None:
        rows.append([short, "SheetGauge no worse", *verdicts])
    return rows


def _rms(errs: list) -> str:
    return "—" if not errs else f"{np.sqrt(np.mean(np.concatenate(errs) ** 2)):.4f}"


def part_d() -> tuple[str, dict]:
    """The small coded board's centres on one 55°-tilted view of the 5×7 board (station
    simulator, 1 grey level): RMS distance to the true projected centres of [Zhang2020]'s
    radial-edge centre and of the ellipse centre with its perspective bias removed (the
    bias computed from the true pose, which is what the calibration converges to)."""
    from sheetgauge.core.calibration import ellipse_center_bias
    from sheetgauge.sim.sensor import Sensor
    from sheetgauge.sim.station import default_camera, default_plane
    from sheetgauge.sim.targets import coded_board_target, render_target, target_pose

    cam, plane = default_camera(), default_plane()
    board = coded_board_target(5, 7, 50.0, codes=preferred_codes(35), center_radius_mm=5.0, ring_inner_radius_mm=10.0,
                            ring_outer_radius_mm=20.0, plate_thickness_mm=2.0)
    pose = target_pose(plane, board, center_xy_mm=(60.0, -40.0), rotation_deg=12.0, tilt_deg=55.0, tilt_axis_deg=30.0, lift_mm=80.0)
    img, tr = render_target(cam, board, pose, sensor=Sensor(read_noise_dn=1.0), seed=55)
    found = {t.code: t for t in detect_coded_targets(img, ring_inner_ratio=2.0, ring_outer_ratio=4.0)}
    pts = [p for p in tr.points if p.code in found]
    truth = np.array([p.center_px for p in pts])
    radial = np.array([found[p.code].center_px for p in pts])
    ell = np.array([found[p.code].ellipse_center_px for p in pts])
    pat = pose.raised(board.plate_thickness_mm)
    xy = np.array([p.xy_mm for p in pts])
    corr = ell - ellipse_center_bias(cam, pat.rvec, pat.tvec, xy, np.full(len(xy), board.center_radius_mm))
    rms = lambda a: float(np.sqrt(np.mean(np.sum((a - truth) ** 2, axis=1))))  # noqa: E731
    mx = lambda a: float(np.max(np.linalg.norm(a - truth, axis=1)))  # noqa: E731
    out = {"decoded": len(pts), "radial_rms": rms(radial), "radial_max": mx(radial), "ellipse_rms": rms(corr), "ellipse_max": mx(corr)}
    best = "bias-corrected ellipse centre" if out["ellipse_rms"] <= out["radial_rms"] else "radial-edge centre"
    text = (
        f"\n5×7 coded board (radii 5/10/20 mm) tilted 55°, 3296×2472, 1 grey level: {len(pts)}/35 decoded. "
        f"Radial-edge centre ([Zhang2020]): RMS {out['radial_rms']:.4f} px, max {out['radial_max']:.4f} px; "
        f"ellipse centre with the perspective bias removed: RMS {out['ellipse_rms']:.4f} px, max {out['ellipse_max']:.4f} px "
        f"(goal RMS ≤ 0.02 px). The better is the {best}; the calibration uses the bias-corrected ellipse centres by default."
    )
    return text, out


def main() -> None:
    t0 = time.time()
    if "--only-c" in sys.argv:
        c, _ = part_c()
        print(c)
        return
    if "--only-d" in sys.argv:
        print(part_d()[0])
        return
    if "--only-cd" in sys.argv:
        # Parts C and D rerun; Parts A and B kept from the stored section, said so
        from _results import RESULTS_DIR

        old = (RESULTS_DIR / "calibration.md").read_text(encoding="utf-8")
        run = old.split("_Run: ", 1)[1].split(";", 1)[0]
        if "Parts A and B are the run of " in old:  # the stored section was itself an --only-cd run
            run = old.split("Parts A and B are the run of ", 1)[1].split(", not rerun", 1)[0]
        ab = old.split("### Part A:", 1)[1].split("\n### Part C:", 1)[0].split("\nTotal ", 1)[0].rstrip()
        c, _ = part_c()
        d, _ = part_d()
        body = (
            f"Parts C and D ran now (`--only-cd`); Parts A and B are the run of {run}, not rerun (a full run takes over "
            "an hour on the shared machine).\n\n### Part A:" + ab
            + "\n\n### Part C: real-photograph conditions, side by side with OpenCV\n" + c
            + "\n\n### Part D: the small coded board's centres at 55° of tilt\n" + d
            + f"\n\nParts C and D took {time.time() - t0:.0f} s."
        )
        write_section("calibration", "Calibration: coded-target centres and full synthetic calibration", body)
        return
    a, sa = part_a()
    b, sb = part_b()
    c, sc = part_c()
    d, sd = part_d()
    body = (
        "### Part A: [Zhang2020], sec. 3.2 simulations (its parameters)\n\n"
        + a
        + "\n\n### Part B: full synthetic calibration (station simulator)\n"
        + b
        + "\n\n### Part C: real-photograph conditions, side by side with OpenCV\n"
        + c
        + "\n\n### Part D: the small coded board's centres at 55° of tilt\n"
        + d
        + f"\n\nTotal {time.time() - t0:.0f} s{' (quick mode)' if QUICK else ''}."
    )
    write_section("calibration", "Calibration: coded-target centres and full synthetic calibration", body)


if __name__ == "__main__":
    main()
