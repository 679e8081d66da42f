"""Camera calibration and the measurement plane ([Geng2016], sec. 3; docs/api.md "Calibrations").

What :func:`calibrate` does
---------------------------
1. Detects the target in every calibration image (a circle grid, or a board of
   12-bit ring-coded targets) and pairs the image points with the target's points (mm).
   Images where the target is not found, or whose size differs, are rejected with the
   reason; at least three must remain.
2. Zhang's method through OpenCV's ``calibrateCameraExtended``: pinhole + the
   5-coefficient distortion of [Geng2016], eq. 5 (``k1 k2 p1 p2 k3``), with standard
   deviations from the column-scaled Jacobian of the whole bundle (OpenCV's own
   under-state poorly determined coefficients by orders of magnitude). Views whose RMS
   is far above the others' are rejected as outliers and the calibration is repeated.
   Then the distortion model is chosen from the data: k3 is fixed at 0 unless it is
   significant (3 σ) and its uncertainty moves the image corners by less than 0.1 px;
   then k2 is fixed at 0 when keeping it free is expected to cost the distortion field
   more than fixing it (estimate² ≤ 2 σ², Mallows' Cp); ``fixed_distortion`` in the
   record says which and why.
3. Beyond the papers, the *perspective bias of ellipse centres*: the centre of the
   ellipse a tilted circle projects to is not the projection of the circle's centre
   (docs/measured-facts.md: 0.13–0.15 px from ~33° of tilt, invisible in the reprojection error). For
   every dot, the current camera and pose predict the ellipse the circle projects to
   (its rim projected through the full lens model and fitted by the same
   Halir–Flusser fit) and hence the offset between ellipse centre and projected
   centre; that offset is subtracted from the measured centre and the calibration is
   repeated until the points stop moving. (For an undistorted image this is the pole of
   the vanishing line w.r.t. the conic.) The report says how much it changed.
   Ring-coded targets are calibrated from their central ellipses with the same
   correction by default (less noisy than the radial-edge centres of [Zhang2020], which
   can be chosen with ``coded_centers="radial"``).
4. The measurement plane from ``plane_image``: the target lying on the backlight,
   ``solvePnP`` with the calibrated camera (iterative, then Levenberg–Marquardt
   refinement, with the same bias correction); the pattern lies
   ``plate_thickness_mm`` *above* the measurement plane, so the plane is the pattern's
   pose lowered by that much (``PlanePose.raised(-plate_thickness_mm)``).
5. The covariance of the intrinsics and the plane pose together
   (:func:`calibration_covariance`, the record's ``covariance``): what a measured
   dimension's calibration uncertainty is propagated from
   (``core.calibration_sensitivity``).
6. Reports: the mean reprojection error ([Geng2016], eq. 14) and the RMS (as OpenCV
   defines it), overall and per image, with every point's residual; the camera height
   above the measurement plane and the scale near the image centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import cv2
import numpy as np

from sheetgauge.core.camera import CameraModel, PlanePose, backproject_to_plane
from sheetgauge.core.ellipses import conic_center, fit_ellipses_batch
from sheetgauge.core.targets.circle_grid import CircleGridNotFound, detect_circle_grid
from sheetgauge.core.targets.corners import BoardNotFound, detect_charuco, detect_chessboard
from sheetgauge.core.targets.model import TargetSpec, TargetSpecError

__all__ = [
    "CalibrationError",
    "CalibrationResult",
    "ImageReport",
    "NotEnoughImagesError",
    "PlaneTargetNotFoundError",
    "TargetSpec",
    "TargetSpecError",
    "CalibrationDetections",
    "calibrate",
    "camera_and_plane",
    "coverage_map",
    "imported_calibration",
    "parse_camera_file",
    "telecentric_calibration",
    "detect_calibration_targets",
    "ellipse_center_bias",
    "imported_uncertainty",
]

_CALIB_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 300, 1e-15)
_STD_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


class CalibrationError(ValueError):
    """A calibration cannot be computed from the given input (the message says why)."""


class NotEnoughImagesError(CalibrationError):
    """Fewer than three usable calibration images."""


class PlaneTargetNotFoundError(CalibrationError):
    """The target could not be found (well enough) in the plane image."""


@dataclass(frozen=True)
class _Observation:
    """Image points of one view paired with target points; ``radius_mm`` is the circle
    radius whose ellipse-centre bias must be corrected (NaN for unbiased points)."""

    name: str
    object_mm: np.ndarray  # (N, 2)
    measured_px: np.ndarray  # (N, 2) as detected
    radius_mm: np.ndarray  # (N,)
    expected: int
    alt_px: np.ndarray | None = None  # coded targets: the radial-edge centres
    alt_radius_mm: np.ndarray | None = None
    # coded targets: further ellipse centres of the same points (the ring's boundaries),
    # each (px (N, 2) with NaN where missing, radius_mm (N,), weight (N,)); the
    # primary set's weight is ``weight``
    more: tuple = ()
    weight: np.ndarray | None = None
    absolute: bool = True  # the points are identified (not only up to the pattern's symmetry)

    def using_radial(self) -> "_Observation":
        if self.alt_px is None:
            return self
        return _Observation(self.name, self.object_mm, self.alt_px, self.alt_radius_mm, self.expected, absolute=self.absolute)


@dataclass(frozen=True)
class CalibrationDetections:
    """The target found in every image (from :func:`detect_calibration_targets`), so
    that several calibrations (e.g. with and without the centre correction) can share
    one detection pass."""

    spec: TargetSpec
    size: tuple[int, int]
    views: tuple[_Observation, ...]
    rejected: tuple[dict, ...]
    plane: _Observation | None
    plane_error: str | None
    n_images: int
    plane_spec: TargetSpec | None = None


def _observe(image: np.ndarray, spec: TargetSpec, name: str) -> _Observation:
    """Detect the target; raises CalibrationError (with the reason) when not usable."""
    if spec.type == "circle_grid":
        try:
            dots = detect_circle_grid(image, spec.rows, spec.cols, polarity=spec.polarity, layout=spec.layout,
                                      origin_dot=spec.origin_diameter_mm > 0)
        except CircleGridNotFound as exc:
            raise CalibrationError(str(exc)) from None
        k = np.array([d.row * spec.cols + d.col for d in dots])
        obj = spec.object_points_mm()[k]
        px = np.array([d.center_px for d in dots], dtype=np.float64)
        absolute = bool(dots and dots[0].absolute)
        # the origin dot's own radius where it is identified; otherwise it is not in view
        rad = spec.radii_mm()[k] if absolute else np.full(len(dots), spec.diameter_mm / 2)
        return _Observation(name, obj, px, rad, spec.n_points, absolute=absolute)
    if spec.type in ("chessboard", "charuco"):
        try:
            corners = detect_chessboard(image, spec.rows, spec.cols) if spec.type == "chessboard" else detect_charuco(image, spec)
        except BoardNotFound as exc:
            raise CalibrationError(str(exc)) from None
        obj = spec.object_points_mm()[np.array([c.id for c in corners])]
        px = np.array([c.center_px for c in corners], dtype=np.float64)
        # corners are unbiased points: no ellipse-centre correction (NaN radius)
        return _Observation(name, obj, px, np.full(len(corners), np.nan), spec.n_points, absolute=spec.type == "charuco")
    from sheetgauge.core.targets.coded import detect_coded_targets

    found = detect_coded_targets(
        image,
        ring_inner_ratio=spec.ring_inner_radius_mm / spec.center_radius_mm,
        ring_outer_ratio=spec.ring_outer_radius_mm / spec.center_radius_mm,
    )
    where = {c: p for c, p in zip(spec.codes, spec.positions_mm)}
    sel = [t for t in found if t.code in where]
    if len(sel) < 6:
        raise CalibrationError(
            f"decoded {len(sel)} of the board's {spec.n_points} coded targets (at least 6 needed)"
            + (f"; {len(found) - len(sel)} other codes seen that are not on this board" if len(found) > len(sel) else "")
        )
    obj = np.array([where[t.code] for t in sel], dtype=np.float64)
    # the central ellipse's centre, whose perspective bias the calibration removes, and
    # [Zhang2020]'s radial-edge centre (unbiased; its ellipse fallbacks get corrected)
    px = np.array([t.ellipse_center_px for t in sel], dtype=np.float64)
    rad = np.full(len(sel), spec.center_radius_mm)
    rpx = np.array([t.center_px for t in sel], dtype=np.float64)
    rrad = np.array([spec.center_radius_mm if t.method == "ellipse" else np.nan for t in sel])
    more = []
    for ratio in (spec.ring_inner_radius_mm / spec.center_radius_mm, spec.ring_outer_radius_mm / spec.center_radius_mm):
        mpx = np.full((len(sel), 2), np.nan)
        mw = np.zeros(len(sel))
        for i, t in enumerate(sel):
            for rr, ell, wt in t.ring_ellipses:
                if abs(rr - ratio) < 1e-9:
                    mpx[i] = ell.center
                    mw[i] = wt
        more.append((mpx, np.full(len(sel), ratio * spec.center_radius_mm), mw))
    w0 = np.array([max(t.n_center_points, 4) / 4.0 for t in sel], dtype=np.float64)
    return _Observation(name, obj, px, rad, spec.n_points, rpx, rrad, tuple(more), w0)


# ------------------------------------------------------------------------------------
# perspective bias of ellipse centres


def ellipse_center_bias(
    camera: CameraModel, rvec: np.ndarray, tvec: np.ndarray, centers_mm: np.ndarray, radius_mm: np.ndarray, n_rim: int = 72
) -> np.ndarray:
    """Offset (px) from the projected centre of each circle to the centre of the ellipse
    fitted to its projected rim, for a pattern at pose ``(rvec, tvec)``.

    Subtracting it from a measured ellipse centre gives the projected circle centre.
    The rim is projected through the full lens model and fitted by the same
    Halir–Flusser fit the detector uses, so distortion is included.
    """
    c = np.asarray(centers_mm, dtype=np.float64).reshape(-1, 2)
    r = np.asarray(radius_mm, dtype=np.float64).reshape(-1)
    t = np.linspace(0, 2 * np.pi, n_rim, endpoint=False)
    rim = c[:, None, :] + r[:, None, None] * np.stack([np.cos(t), np.sin(t)], -1)[None]
    pts3 = np.concatenate([rim.reshape(-1, 2), c], axis=0)
    pts3 = np.column_stack([pts3, np.zeros(len(pts3))])
    proj, _ = cv2.projectPoints(pts3, np.asarray(rvec, float), np.asarray(tvec, float), camera.camera_matrix, camera.dist_coeffs)
    proj = proj.reshape(-1, 2)
    rim_px = proj[: len(c) * n_rim].reshape(len(c), n_rim, 2)
    ctr_px = proj[len(c) * n_rim :]
    return conic_center(fit_ellipses_batch(rim_px)) - ctr_px


def _corrected(obs: _Observation, camera: CameraModel, rvec, tvec) -> np.ndarray:
    px = obs.measured_px.copy()
    m = np.isfinite(obs.radius_mm)
    if np.any(m):
        px[m] -= ellipse_center_bias(camera, rvec, tvec, obs.object_mm[m], obs.radius_mm[m])
    if obs.more:
        # weighted mean of all bias-corrected ellipse centres of each point
        w0 = obs.weight if obs.weight is not None else np.ones(len(px))
        acc = px * w0[:, None]
        wsum = w0.copy()
        for mpx, mrad, mw in obs.more:
            ok = np.all(np.isfinite(mpx), axis=1) & np.isfinite(mrad) & (mw > 0)
            if not np.any(ok):
                continue
            c = mpx[ok] - ellipse_center_bias(camera, rvec, tvec, obs.object_mm[ok], mrad[ok])
            acc[ok] += c * mw[ok, None]
            wsum[ok] += mw[ok]
        px = acc / wsum[:, None]
    return px


# ------------------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class ImageReport:
    """One calibration image: points found and their reprojection residuals."""

    name: str
    points_found: int
    points_expected: int
    mean_reprojection_px: float
    rms_reprojection_px: float
    points_px: np.ndarray = field(repr=False)
    residuals_px: np.ndarray = field(repr=False)
    object_points_mm: np.ndarray = field(repr=False)
    center_correction_px: np.ndarray = field(repr=False)

    @classmethod
    def from_residuals(cls, name: str, obs, points_px: np.ndarray, residuals_px: np.ndarray) -> "ImageReport":
        """The report of one image from its centres and their reprojection residuals
        (mean: [Geng2016] eq. 14; RMS as OpenCV reports it)."""
        d = np.linalg.norm(residuals_px, axis=1)
        return cls(
            name=name,
            points_found=len(points_px),
            points_expected=obs.expected,
            mean_reprojection_px=float(d.mean()),
            rms_reprojection_px=float(np.sqrt(np.mean(d**2))),
            points_px=points_px,
            residuals_px=residuals_px,
            object_points_mm=obs.object_mm,
            center_correction_px=obs.measured_px - points_px,
        )

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "points_found": int(self.points_found),
            "points_expected": int(self.points_expected),
            "mean_reprojection_px": float(self.mean_reprojection_px),
            "rms_reprojection_px": float(self.rms_reprojection_px),
            "points_px": np.round(self.points_px, 5).tolist(),
            "residuals_px": np.round(self.residuals_px, 6).tolist(),
            "object_points_mm": np.round(self.object_points_mm, 6).tolist(),
            "max_center_correction_px": float(np.max(np.linalg.norm(self.center_correction_px, axis=1)))
            if len(self.center_correction_px)
            else 0.0,
        }


@dataclass(frozen=True)
class CalibrationResult:
    """A finished calibration; :meth:`to_dict` gives the docs/api.md fields plus extras."""

    camera: CameraModel
    plane: PlanePose
    pattern_plane: PlanePose
    rms_reprojection_px: float
    mean_reprojection_px: float
    per_image: tuple[ImageReport, ...]
    rejected_images: tuple[dict, ...]
    std_intrinsics: dict
    plane_image: ImageReport
    center_correction: dict
    target: TargetSpec
    mm_per_px: float
    fixed_distortion: tuple[dict, ...] = ()
    plane_target: TargetSpec | None = None  # the plane image's target when not ``target``
    rejected_points: tuple[dict, ...] = ()
    # (intrinsics, pattern plane pose) covariance, COVARIANCE_PARAMETERS order
    covariance: np.ndarray | None = None

    @property
    def camera_height_mm(self) -> float:
        return self.plane.camera_height_mm

    def to_dict(self) -> dict:
        K = self.camera.camera_matrix
        return {
            "rms_reprojection_px": float(self.rms_reprojection_px),
            "mean_reprojection_px": float(self.mean_reprojection_px),
            "image_size": [int(self.camera.image_size[0]), int(self.camera.image_size[1])],
            "camera_matrix": K.tolist(),
            "dist_coeffs": [float(x) for x in self.camera.dist_coeffs[:5]],
            "plane": {
                "rvec": [float(x) for x in self.plane.rvec],
                "tvec": [float(x) for x in self.plane.tvec],
                "camera_height_mm": float(self.plane.camera_height_mm),
            },
            "mm_per_px": float(self.mm_per_px),
            "per_image": [r.to_dict() for r in self.per_image],
            "rejected_images": [dict(r) for r in self.rejected_images],
            "std_deviations": dict(self.std_intrinsics),
            "plane_image": self.plane_image.to_dict(),
            # the same under a name the API record keeps (its plane_image is the image reference)
            "plane_image_report": self.plane_image.to_dict(),
            "center_correction": dict(self.center_correction),
            "plate_thickness_mm": float((self.plane_target or self.target).plate_thickness_mm),
            "target_type": self.target.type,
            "kind": "computed",
            "target": self.target.to_dict(),
            "plane_target": (self.plane_target or self.target).to_dict(),
            "coverage": coverage_map(self.per_image, self.camera.image_size),
            "rejected_points": [dict(r) for r in self.rejected_points],
            "fixed_distortion": [dict(f) for f in self.fixed_distortion],
            "covariance": None if self.covariance is None else {
                "parameters": list(COVARIANCE_PARAMETERS), "matrix": self.covariance.tolist()},
        }


# The coverage map divides the image into this many cells across (and proportionally
# down): coarse enough that one view's grid fills several cells, fine enough that an
# uncovered corner (where the distortion is least determined) shows.
COVERAGE_CELLS_X = 8
# A point whose reprojection residual exceeds this many times the calibration's RMS is
# listed in ``rejected_points`` (kept in the fit, flagged for the metrologist).
FLAG_RESIDUAL_RATIO = 5.0


def coverage_map(reports: Sequence["ImageReport"], image_size: tuple[int, int]) -> dict:
    """Where in the field the pose images' points were: counts per cell of a
    ``COVERAGE_CELLS_X`` × proportional grid over the image, and the fraction of cells
    with at least one point (the distortion is determined only where there are points)."""
    w, h = image_size
    nx = COVERAGE_CELLS_X
    ny = max(1, int(round(nx * h / w)))
    counts = np.zeros((ny, nx), dtype=int)
    for r in reports:
        p = np.asarray(r.points_px, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            continue
        ix = np.clip((p[:, 0] + 0.5) * nx / w, 0, nx - 1).astype(int)
        iy = np.clip((p[:, 1] + 0.5) * ny / h, 0, ny - 1).astype(int)
        np.add.at(counts, (iy, ix), 1)
    return {"cells_x": nx, "cells_y": ny, "counts": counts.tolist(), "covered_fraction": float(np.mean(counts > 0))}


def _flagged_points(reports: Sequence["ImageReport"], rms: float) -> list[dict]:
    """Points not found in each image, and points whose residual is far above the RMS."""
    out: list[dict] = []
    for r in reports:
        miss = int(r.points_expected) - int(r.points_found)
        if miss > 0:
            out.append({"image": r.name, "points": miss, "action": "not used",
                        "reason": "not found whole (outside the image, cut by its border, occluded, or its edge could not be fitted)"})
        d = np.linalg.norm(np.asarray(r.residuals_px).reshape(-1, 2), axis=1)
        for k in np.nonzero(d > FLAG_RESIDUAL_RATIO * max(rms, 1e-6))[0]:
            out.append({"image": r.name, "index": int(k), "point_mm": [float(x) for x in r.object_points_mm[k]],
                        "residual_px": float(d[k]), "action": "kept, flagged",
                        "reason": f"residual {d[k]:.3f} px > {FLAG_RESIDUAL_RATIO:g} x the RMS {rms:.3f} px"})
    return out


def camera_and_plane(record: dict) -> tuple[CameraModel, PlanePose]:
    """Rebuild the camera and the measurement plane from a stored calibration record
    (the dict of :meth:`CalibrationResult.to_dict`, or the API record)."""
    try:
        K = np.asarray(record["camera_matrix"], dtype=np.float64).reshape(3, 3)
        D = np.asarray(record["dist_coeffs"], dtype=np.float64).ravel()
        size = tuple(int(x) for x in record["image_size"])
        pl = record["plane"]
        plane = PlanePose(np.asarray(pl["rvec"], dtype=np.float64), np.asarray(pl["tvec"], dtype=np.float64))
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(f"not a complete calibration record ({exc!s}): need camera_matrix, dist_coeffs, image_size, plane.rvec/tvec") from None
    if len(size) != 2 or D.size < 4:
        raise CalibrationError("a calibration record needs image_size [w, h] and dist_coeffs [k1, k2, p1, p2, k3]")
    return CameraModel(K, D, size), plane


# ------------------------------------------------------------------------------------
# the calibration


def _errors(obs_px: np.ndarray, obj_mm: np.ndarray, camera: CameraModel, rvec, tvec) -> np.ndarray:
    P = np.column_stack([obj_mm, np.zeros(len(obj_mm))])
    proj, _ = cv2.projectPoints(P, rvec, tvec, camera.camera_matrix, camera.dist_coeffs)
    return obs_px - proj.reshape(-1, 2)


_DIST_FLAGS = {"k2": cv2.CALIB_FIX_K2, "k3": cv2.CALIB_FIX_K3}
_DIST_INDEX = {"k1": 0, "k2": 1, "p1": 2, "p2": 3, "k3": 4}


def _zhang(
    obs: Sequence[_Observation],
    points: Sequence[np.ndarray],
    size: tuple[int, int],
    guess: CameraModel | None,
    fixed: Sequence[str] = (),
):
    """Zhang's method; ``fixed`` names distortion coefficients held at 0 (``k2``, ``k3``).
    Returns the standard deviations of :func:`_intrinsic_std` (not OpenCV's)."""
    objp = [np.column_stack([o.object_mm, np.zeros(len(o.object_mm))]).astype(np.float64) for o in obs]
    imgp = [p.astype(np.float64).reshape(-1, 1, 2) for p in points]
    flags = 0
    K0 = np.eye(3)
    D0 = np.zeros(5)
    if guess is not None:
        flags |= cv2.CALIB_USE_INTRINSIC_GUESS
        K0, D0 = guess.camera_matrix.copy(), guess.dist_coeffs.copy()
    for name in fixed:
        flags |= _DIST_FLAGS[name]
        D0[_DIST_INDEX[name]] = 0.0
    rms, K, D, rv, tv, _sdi, _sde, pve = cv2.calibrateCameraExtended(
        objp, imgp, size, K0, D0, flags=flags, criteria=_CALIB_CRITERIA
    )
    cam = CameraModel(K, D.ravel()[:5], size)
    rv = [np.asarray(r).ravel() for r in rv]
    tv = [np.asarray(t).ravel() for t in tv]
    sd = _intrinsic_std(objp, imgp, cam, rv, tv, fixed)
    return float(rms), cam, rv, tv, sd, pve.ravel()


def _intrinsic_std(objp, imgp, cam: CameraModel, rv, tv, fixed: Sequence[str] = (), return_covariance: bool = False):
    """Standard deviations of (fx, fy, cx, cy, k1, k2, p1, p2, k3) from the Jacobian of
    the whole bundle (intrinsics + every view's pose), 0 for fixed coefficients, inf for
    directions the data do not determine at all.

    OpenCV's own ``stdDeviationsIntrinsics`` inverts the unscaled normal matrix (its
    columns span ~1e-5 to ~1e4 px per unit), which truncates exactly the poorly
    determined directions: on a 640x480 view with a long lens it reported k2 = -7.0
    +- 0.008 where k2 moves no point by more than 1e-4 px per unit. Scaling every
    column to unit norm before the SVD gives the honest figure.
    """
    fixed_idx = {4 + _DIST_INDEX[n] for n in fixed} if fixed else set()
    free = [i for i in range(9) if i not in fixed_idx]
    nv = len(objp)
    n = sum(2 * len(o) for o in objp)
    p = len(free) + 6 * nv
    A = np.zeros((n, p))
    res = []
    r0 = 0
    for v in range(nv):
        proj, J = cv2.projectPoints(objp[v], rv[v], tv[v], cam.camera_matrix, cam.dist_coeffs)
        res.append((imgp[v].reshape(-1, 2) - proj.reshape(-1, 2)).ravel())
        Ji = J[:, 6:15]  # fx fy cx cy k1 k2 p1 p2 k3
        m = Ji.shape[0]
        A[r0 : r0 + m, : len(free)] = Ji[:, free]
        A[r0 : r0 + m, len(free) + 6 * v : len(free) + 6 * v + 6] = J[:, :6]
        r0 += m
    r = np.concatenate(res)
    s2 = float(r @ r) / max(n - p, 1)
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    _, sv, Vt = np.linalg.svd(A / scale, full_matrices=False)
    out = np.zeros(9)
    with np.errstate(divide="ignore"):
        inv = np.where(sv > sv[0] * 1e-13, 1.0 / sv**2, np.inf)
    var = (Vt[:, : len(free)] ** 2 * inv[:, None]).sum(axis=0) * s2 / scale[: len(free)] ** 2
    out[free] = np.sqrt(var)
    if not return_covariance:
        return out
    cov = np.zeros((9, 9))
    if np.isfinite(inv).all():
        V = Vt[:, : len(free)] / scale[: len(free)]
        cov[np.ix_(free, free)] = (V.T * inv) @ V * s2
    else:
        cov[:] = np.nan
    return out, cov, s2


# The distortion model: k3, then k2, is fixed at 0 where the views do not determine it
# well enough. The two get different rules because their prior odds of being 0 differ.
#
# k2 (real lenses seldom have k2 = 0): Mallows' Cp. Fixing a coefficient whose truth
# is t biases the fitted field by t d (d: the direction in which the refit of the other
# parameters absorbs it), keeping it free adds variance sigma² d d' (to first order the
# two models' fields differ by est * d, uncorrelated with the restricted fit), so at
# every point of the image the expected squared field error is t² |d|² fixed and
# sigma² |d|² free; est² - sigma² estimates t² without bias, so k2 is kept when
# est² > 2 sigma². A test of significance at 3 sigma fixed coefficients the data do
# show: on a small 4 x 11 grid in a 640 x 480 view k2 = 0.026 +- 0.012 (truth 0.05),
# fixed at 0, pulled k1 from -0.0775 to -0.0752 (truth -0.08) and left a 0.25 px
# distortion-field error.
#
# k3 (0, or negligible, for all but wide-angle lenses; OpenCV users fix it with
# CALIB_FIX_K3 unless they need it): kept only when significant at 3 sigma and its
# standard deviation moves the image corners by less than 0.1 px. Cp would keep a null
# k3 in 16 % of calibrations (P(|z| > sqrt 2)), and k3 trades off almost one to one with
# k2 (correlation > 0.9), so each of those would multiply k2's standard deviation
# several times (wide lens, 9 x 11 grid: 0.058 instead of ~0.01).
_K2_KEEP_Z2 = 2.0  # Cp: keep k2 when est² > 2 sigma²
_K3_SIGNIFICANCE = 3.0
_K3_CORNER_PX = 0.1


def _choose_distortion_model(obs, points, size, fit):
    """Fix k3, then k2, at 0 where the views do not determine them well enough (the
    rules above; see :func:`calibrate`). ``fit`` is the result of ``_zhang`` with
    everything free; returns ``(fit, fixed_names, reasons)``; each reason also gives how far the
    coefficient's standard deviation moves the image corners (``corner_effect_px``)."""
    fixed: list[str] = []
    reasons: list[dict] = []
    w, h = size
    for name, power in (("k3", 6), ("k2", 4)):
        _, cam, _, _, sd, _ = fit
        i = _DIST_INDEX[name]
        val, std = float(cam.dist_coeffs[i]), float(sd[4 + i])
        # the image corner farthest from the principal point, in normalised coordinates
        cx, cy = cam.principal_point_px
        corner = np.hypot(max(cx, w - 1 - cx) / cam.fx, max(cy, h - 1 - cy) / cam.fy)
        corner_px = std * corner ** (power + 1) * cam.fx if np.isfinite(std) else np.inf
        why = None
        if not np.isfinite(std):
            why = "not determined at all by the views"
        elif name == "k3" and abs(val) < _K3_SIGNIFICANCE * std:
            why = f"not significant: estimate {val:.4g} with standard deviation {std:.3g} (< {_K3_SIGNIFICANCE:g} sigma)"
        elif name == "k3" and corner_px > _K3_CORNER_PX:
            why = (
                f"too poorly determined over the field: its standard deviation {std:.3g} moves the image corners by "
                f"{corner_px:.3g} px (> {_K3_CORNER_PX} px); the views cover too little of the image"
            )
        elif name == "k2" and val**2 <= _K2_KEEP_Z2 * std**2:
            why = (
                f"not worth its variance: estimate {val:.4g} with standard deviation {std:.3g} "
                f"({abs(val) / std:.2f} sigma <= sqrt({_K2_KEEP_Z2:g})): free, it would add more uncertainty to "
                "the distortion field than fixing it is expected to bias it"
            )
        if why is None:
            break  # keep it, and the lower orders with it
        fixed.append(name)
        reasons.append({"coefficient": name, "estimate": val, "std": std, "corner_effect_px": float(corner_px), "reason": why})
        fit = _zhang(obs, points, size, None, fixed)
    return fit, fixed, reasons


def _to_size(image: np.ndarray) -> tuple[int, int]:
    a = np.asarray(image)
    if a.ndim not in (2, 3) or a.shape[0] < 16 or a.shape[1] < 16:
        raise CalibrationError(f"not an image: array of shape {a.shape}")
    return int(a.shape[1]), int(a.shape[0])


def _solve_plane(camera: CameraModel, obs: _Observation, correct: bool):
    obj3 = np.column_stack([obs.object_mm, np.zeros(len(obs.object_mm))])
    px = obs.measured_px
    ok, rvec, tvec = cv2.solvePnP(obj3, px, camera.camera_matrix, camera.dist_coeffs, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise PlaneTargetNotFoundError("the plane image's target pose could not be solved")
    rvec, tvec = cv2.solvePnPRefineLM(obj3, px, camera.camera_matrix, camera.dist_coeffs, rvec, tvec)
    for _ in range(5 if correct else 0):
        newpx = _corrected(obs, camera, rvec, tvec)
        rvec, tvec = cv2.solvePnPRefineLM(obj3, newpx, camera.camera_matrix, camera.dist_coeffs, rvec.copy(), tvec.copy())
        if np.max(np.abs(newpx - px)) < 1e-6:
            px = newpx
            break
        px = newpx
    return rvec.ravel(), tvec.ravel(), px


# The calibration's parameters whose covariance the record carries (``covariance``):
# the intrinsics, then the pose of the pattern lying on the plane (OpenCV's rvec, tvec).
COVARIANCE_PARAMETERS = _STD_NAMES + ("plane_rx", "plane_ry", "plane_rz", "plane_tx", "plane_ty", "plane_tz")


def calibration_covariance(cov_k: np.ndarray, s2: float, camera: CameraModel, plane_obs: _Observation, rvec, tvec) -> np.ndarray | None:
    """The 15x15 covariance of (intrinsics, plane pose) (:data:`COVARIANCE_PARAMETERS`).

    The plane pose is solved from the plane image with the calibrated intrinsics, so its
    error has two parts: its own points' noise (variance ``s2`` per coordinate, the
    bundle's) and the intrinsics' error carried through the solve. To first order,
    with ``Jp``, ``Jk`` the plane image's projection Jacobians with respect to the pose
    and the intrinsics, ``N = Jpᵀ Jp`` and ``G = -N⁻¹ Jpᵀ Jk``:
    ``Σp = s2 N⁻¹ + G Σk Gᵀ`` and ``Σpk = G Σk``. The correlations matter: a focal
    length error is largely absorbed by the plane's distance, so a length on the plane
    changes far less than ``L σ_f / f`` (what counting them independently gives).
    None when an intrinsic direction is undetermined.
    """
    if not np.isfinite(cov_k).all():
        return None
    obj3 = np.column_stack([plane_obs.object_mm, np.zeros(len(plane_obs.object_mm))]).astype(np.float64)
    _, J = cv2.projectPoints(obj3, np.asarray(rvec, float), np.asarray(tvec, float), camera.camera_matrix,
                             camera.dist_coeffs)
    Jp, Jk = J[:, :6], J[:, 6:15]
    N = Jp.T @ Jp
    Ninv = np.linalg.inv(N)
    G = -Ninv @ Jp.T @ Jk
    cov = np.zeros((15, 15))
    cov[:9, :9] = cov_k
    cov[9:, :9] = G @ cov_k
    cov[:9, 9:] = cov[9:, :9].T
    cov[9:, 9:] = s2 * Ninv + G @ cov_k @ G.T
    return 0.5 * (cov + cov.T)


def detect_calibration_targets(
    images: Sequence[tuple[str, np.ndarray]], target: dict, plane_image: np.ndarray, plane_target: dict | None = None
) -> CalibrationDetections:
    """Parse the target and find it in every image (see :func:`calibrate`).

    ``plane_target``: the target lying in the plane image, when it is not the pose
    images' one (default: the same). The plane image may show part of its target when
    that target identifies its points (:attr:`TargetSpec.has_absolute_origin`: coded
    targets, ChArUco, a circle grid whose origin dot is in view); a plain circle grid
    or a chessboard must be seen whole there, or the plane's origin would be a guess.
    """
    spec = TargetSpec.from_dict(target)
    if plane_target is None and isinstance(target, dict):
        plane_target = target.get("plane_target")  # as the API stores it
    pspec = spec if plane_target is None else TargetSpec.from_dict(plane_target)
    if images is None or len(images) < 3:
        raise NotEnoughImagesError(
            f"got {0 if images is None else len(images)} calibration images; at least 3 views of the target "
            "in different tilted poses are needed (Zhang's method)"
        )
    size = None
    obs: list[_Observation] = []
    rejected: list[dict] = []
    for k, item in enumerate(images):
        try:
            name, img = item
        except (TypeError, ValueError):
            raise CalibrationError(f"images[{k}] must be a (name, image) pair") from None
        name = str(name)
        try:
            sz = _to_size(img)
            if size is None:
                size = sz
            elif sz != size:
                raise CalibrationError(f"image size {sz[0]}x{sz[1]} differs from the first image's {size[0]}x{size[1]}")
            obs.append(_observe(img, spec, name))
        except CalibrationError as exc:
            rejected.append({"name": name, "reason": str(exc)})
    if len(obs) < 3:
        why = "; ".join(f"{r['name']}: {r['reason']}" for r in rejected)
        raise NotEnoughImagesError(
            f"only {len(obs)} of {len(images)} calibration images show the target usably (3 needed). {why}"
        )
    plane, perr = None, None
    try:
        psz = _to_size(plane_image)
        if psz != size:
            raise CalibrationError(f"it is {psz[0]}x{psz[1]}, the calibration images {size[0]}x{size[1]}")
        plane = _observe(plane_image, pspec, "plane_image")
        if not plane.absolute and len(plane.object_mm) < pspec.n_points:
            hint = " (or use a grid with a larger origin dot, a ChArUco or a coded board)" if pspec.type == "circle_grid" else ""
            raise CalibrationError(
                f"it shows {len(plane.object_mm)} of the target's {pspec.n_points} points; a {pspec.type} without an "
                f"identified origin must be in view whole to fix the measurement plane's origin{hint}"
            )
    except CalibrationError as exc:
        plane, perr = None, str(exc)
    return CalibrationDetections(spec, size, tuple(obs), tuple(rejected), plane, perr, len(images), pspec)


def calibrate(
    images: Sequence[tuple[str, np.ndarray]],
    target: dict,
    plane_image: np.ndarray,
    *,
    correct_center_bias: bool = True,
    max_bias_iterations: int = 6,
    coded_centers: str = "ellipse",
    detections: CalibrationDetections | None = None,
    distortion_model: str = "auto",
    plane_target: dict | None = None,
) -> CalibrationResult:
    """Calibrate the camera and the measurement plane (see the module docstring).

    Parameters
    ----------
    images : ``(name, image)`` pairs of the target in different poses (>= 3).
    target : the docs/api.md target JSON (``circle_grid`` or ``coded_targets``).
    plane_image : the target lying flat on the measurement plane.
    correct_center_bias : remove the perspective bias of ellipse centres.
    coded_centers : for coded boards, ``"ellipse"`` (central ellipse centres with the
        bias removed from the pose, the default: they use the whole rim and are the less
        noisy) or ``"radial"`` ([Zhang2020]'s radial-edge centres).
    detections : reuse a :func:`detect_calibration_targets` result (``images``,
        ``target`` and ``plane_image`` are then ignored).
    distortion_model : ``"auto"`` (default) fixes k3, then k2, at 0 when the views do
        not determine them (views that cover too little of the field, or a long lens):
        k3 when its estimate is below 3 standard deviations or its standard deviation
        moves the image corners by more than 0.1 px; k2 when its estimate is within
        sqrt(2) standard deviations of 0 (free, it would cost the field more than
        fixing it). The record's ``fixed_distortion`` lists what was fixed
        and why. ``"full"`` keeps all five coefficients free.

    Raises
    ------
    TargetSpecError, NotEnoughImagesError, PlaneTargetNotFoundError, CalibrationError
        (all ``ValueError``) with a message that says what to change.
    """
    if coded_centers not in ("ellipse", "radial"):
        raise CalibrationError(f"coded_centers must be 'ellipse' or 'radial', got {coded_centers!r}")
    if distortion_model not in ("auto", "full"):
        raise CalibrationError(f"distortion_model must be 'auto' or 'full', got {distortion_model!r}")
    det = detections if detections is not None else detect_calibration_targets(images, target, plane_image, plane_target)
    pspec = det.plane_spec or det.spec
    obs = [o.using_radial() if coded_centers == "radial" else o for o in det.views]
    rejected = list(det.rejected)
    _require_three(obs, rejected, det.n_images)
    fit, obs, fixed, fixed_reasons = _fit_intrinsics(obs, det.size, rejected, distortion_model)
    cam_uncorrected, rms_uncorrected = fit[1], fit[0]
    points, fit, iters, last_move = _remove_center_bias(obs, det.size, fit, fixed, correct_center_bias, max_bias_iterations)
    _, cam, rv, tv, sdi, _ = fit
    reports, rms, mean = _view_reports(obs, points, cam, rv, tv)

    pobs, pattern_plane, plane_report = _measurement_plane(det, cam, coded_centers, correct_center_bias)
    plane = pattern_plane.raised(-pspec.plate_thickness_mm)  # the pattern is plate_thickness above the plane
    correction = _correction_summary(
        reports, cam, cam_uncorrected, plane, pobs, pspec, correct_center_bias, iters, last_move, rms_uncorrected, rms
    )
    return CalibrationResult(
        camera=cam,
        plane=plane,
        pattern_plane=pattern_plane,
        rms_reprojection_px=rms,
        mean_reprojection_px=mean,
        per_image=tuple(reports),
        rejected_images=tuple(rejected),
        std_intrinsics={n: float(v) for n, v in zip(_STD_NAMES, sdi[: len(_STD_NAMES)])},
        plane_image=plane_report,
        center_correction=correction,
        target=det.spec,
        plane_target=pspec,
        rejected_points=tuple(_flagged_points([*reports, plane_report], rms)),
        mm_per_px=_mm_per_px_at_centre(cam, plane),
        fixed_distortion=tuple(fixed_reasons),
        covariance=_bundle_covariance(obs, points, cam, rv, tv, fixed, pobs, pattern_plane),
    )


def _bundle_covariance(obs, points, cam, rv, tv, fixed, pobs, pattern_plane: PlanePose) -> np.ndarray | None:
    """Step 5 of :func:`calibrate`: the covariance of (intrinsics, plane pose)."""
    objp = [np.column_stack([o.object_mm, np.zeros(len(o.object_mm))]).astype(np.float64) for o in obs]
    _, cov_k, s2 = _intrinsic_std(objp, [p.astype(np.float64).reshape(-1, 1, 2) for p in points], cam, rv, tv, fixed,
                                  return_covariance=True)
    return calibration_covariance(cov_k, s2, cam, pobs, pattern_plane.rvec, pattern_plane.tvec)


def _measurement_plane(det: CalibrationDetections, cam: CameraModel, coded_centers: str, correct: bool):
    """Step 4 of :func:`calibrate`: the pattern's pose in the plane image with the
    calibrated camera. Returns ``(plane observation, pattern pose, its report)``."""
    if det.plane is None:
        raise PlaneTargetNotFoundError(f"plane_image: {det.plane_error}")
    pobs = det.plane.using_radial() if coded_centers == "radial" else det.plane
    prv, ptv, ppx = _solve_plane(cam, pobs, correct)
    report = ImageReport.from_residuals("plane_image", pobs, ppx, _errors(ppx, pobs.object_mm, cam, prv, ptv))
    return pobs, PlanePose(prv, ptv), report


def _require_three(obs: Sequence[_Observation], rejected: Sequence[dict], n_images: int) -> None:
    if len(obs) < 3:
        why = "; ".join(f"{r['name']}: {r['reason']}" for r in rejected)
        raise NotEnoughImagesError(
            f"only {len(obs)} of {n_images} calibration images show the target usably (3 needed). {why}"
        )


def _fit_intrinsics(obs: list[_Observation], size, rejected: list[dict], distortion_model: str):
    """Step 2 of :func:`calibrate`: Zhang's method on the measured centres, outlier views
    rejected (appended to ``rejected``), then the distortion model the data can carry.
    Returns ``(fit, views kept, fixed coefficient names, reasons)``, ``fit`` as ``_zhang``'s."""
    obs = list(obs)
    fixed: list[str] = []
    points = [o.measured_px for o in obs]
    fit = _zhang(obs, points, size, None, fixed)
    while len(obs) > 3:
        pve = fit[5]
        med = float(np.median(pve))
        worst = int(np.argmax(pve))
        if pve[worst] <= max(4.0 * med, 0.5):
            break
        rejected.append(
            {"name": obs[worst].name, "reason": f"outlier view: RMS {pve[worst]:.3f} px vs median {med:.3f} px"}
        )
        del obs[worst]
        points = [o.measured_px for o in obs]
        fit = _zhang(obs, points, size, None, fixed)
    fixed_reasons: list[dict] = []
    if distortion_model == "auto":
        fit, fixed, fixed_reasons = _choose_distortion_model(obs, points, size, fit)
    return fit, obs, fixed, fixed_reasons


def _remove_center_bias(obs, size, fit, fixed, correct: bool, max_iterations: int):
    """Step 3 of :func:`calibrate`: subtract each dot's ellipse-centre bias predicted by
    the current camera and pose, recalibrate, until the points stop moving.
    Returns ``(points, fit, iterations, last point move px)``."""
    points = [o.measured_px for o in obs]
    iters, last_move = 0, 0.0
    if not (correct and any(np.any(np.isfinite(o.radius_mm)) for o in obs)):
        return points, fit, iters, last_move
    _, cam, rv, tv, _, _ = fit
    for iters in range(1, max_iterations + 1):
        new_points = [_corrected(o, cam, r, t) for o, r, t in zip(obs, rv, tv)]
        last_move = max(float(np.max(np.abs(a - b))) for a, b in zip(new_points, points))
        points = new_points
        fit = _zhang(obs, points, size, cam, fixed)
        _, cam, rv, tv, _, _ = fit
        if last_move < 1e-5:
            break
    return points, fit, iters, last_move


def _view_reports(obs, points, cam: CameraModel, rv, tv) -> tuple[list[ImageReport], float, float]:
    """Every view's report, and the RMS and mean reprojection error over all points."""
    reports, all_err = [], []
    for o, p, r, t in zip(obs, points, rv, tv):
        e = _errors(p, o.object_mm, cam, r, t)
        all_err.append(e)
        reports.append(ImageReport.from_residuals(o.name, o, p, e))
    dn = np.linalg.norm(np.concatenate(all_err), axis=1)
    return reports, float(np.sqrt(np.mean(dn**2))), float(dn.mean())


def _mm_per_px_at_centre(camera: CameraModel, plane: PlanePose) -> float:
    """The plane's scale at the image centre (mean of one pixel's step in u and in v)."""
    w, h = camera.image_size
    c = np.array([(w - 1) / 2, (h - 1) / 2])
    q = backproject_to_plane(camera, plane, np.array([c - [0.5, 0], c + [0.5, 0], c - [0, 0.5], c + [0, 0.5]]))
    return float((np.linalg.norm(q[1] - q[0]) + np.linalg.norm(q[3] - q[2])) / 2)


def _correction_summary(reports, cam, cam_uncorrected, plane, pobs, pspec, correct: bool, iters: int, last_move: float,
                        rms_uncorrected: float, rms: float) -> dict:
    """What the centre correction changed (the record's ``center_correction``)."""
    corr = np.concatenate([r.center_correction_px for r in reports])
    cn = np.linalg.norm(corr, axis=1)
    unc_plane = None
    if correct and cn.max() > 0:
        try:
            urv, utv, _ = _solve_plane(cam_uncorrected, pobs, False)
            unc_plane = PlanePose(urv, utv).raised(-pspec.plate_thickness_mm)
        except CalibrationError:
            unc_plane = None
    Ku, Kc = cam_uncorrected.camera_matrix, cam.camera_matrix
    return {
        "applied": bool(correct and cn.max() > 0),
        "iterations": int(iters),
        "last_point_move_px": float(last_move),
        "mean_correction_px": float(cn.mean()),
        "max_correction_px": float(cn.max()),
        "fx_change_px": float(Kc[0, 0] - Ku[0, 0]),
        "fy_change_px": float(Kc[1, 1] - Ku[1, 1]),
        "fx_change_percent": float(100 * (Kc[0, 0] - Ku[0, 0]) / Ku[0, 0]),
        "principal_point_change_px": [float(Kc[0, 2] - Ku[0, 2]), float(Kc[1, 2] - Ku[1, 2])],
        "dist_coeffs_change": [float(a - b) for a, b in zip(cam.dist_coeffs, cam_uncorrected.dist_coeffs)],
        "rms_reprojection_before_px": float(rms_uncorrected),
        "rms_reprojection_after_px": rms,
        "camera_height_change_mm": float(plane.camera_height_mm - unc_plane.camera_height_mm) if unc_plane else 0.0,
    }


# ------------------------------------------------------------------------------------
# a camera calibrated elsewhere

# A telecentric lens is modelled as a pinhole this far away (mm): its perspective
# changes the scale by T / D, 5e-6 for a 5 mm thick part: far below any measurement.
TELECENTRIC_DISTANCE_MM = 1.0e6

_K_KEYS = ("camera_matrix", "cameraMatrix", "K", "intrinsic_matrix")
_D_KEYS = ("distortion_coefficients", "dist_coeffs", "distCoeffs", "D", "distortion")


def _matrix(v) -> np.ndarray:
    if isinstance(v, dict) and "data" in v:  # ROS / OpenCV-JSON style {rows, cols, data}
        return np.asarray(v["data"], dtype=np.float64)
    return np.asarray(v, dtype=np.float64)


def parse_camera_file(text: str) -> CameraModel:
    """A camera from an OpenCV ``FileStorage`` file (YAML/XML/JSON as ``cv2.FileStorage``
    writes it, ``!!opencv-matrix`` nodes) or a plain JSON/YAML mapping (ROS
    ``camera_info`` style ``{rows, cols, data}`` matrices or nested lists) with a camera
    matrix, distortion coefficients (k1 k2 p1 p2 [k3]) and the image size
    (``image_width``/``image_height`` or ``image_size``). Raises CalibrationError."""
    if not isinstance(text, str) or not text.strip():
        raise CalibrationError("the camera file is empty")
    K, D, size = _read_file_storage(text)
    if K is None or D is None:
        K, D, size = _read_mapping(text, size)
    return _checked_camera(K, D, size)


def _read_file_storage(text: str):
    """``(K, D, size)`` from an OpenCV ``FileStorage`` text, each None where absent."""
    K = D = size = None
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        ok = fs.isOpened()
    except cv2.error:
        ok = False
    if not ok:
        return K, D, size

    def mat(node):
        try:
            return None if node.empty() else node.mat()
        except cv2.error:  # not an !!opencv-matrix node
            return None

    K = next((m for m in (mat(fs.getNode(k)) for k in _K_KEYS) if m is not None), None)
    D = next((m for m in (mat(fs.getNode(k)) for k in _D_KEYS) if m is not None), None)
    w, h = fs.getNode("image_width"), fs.getNode("image_height")
    if not w.empty() and not h.empty() and w.isReal() | w.isInt():
        size = (int(w.real()), int(h.real()))
    elif mat(fs.getNode("image_size")) is not None:
        size = tuple(int(x) for x in np.asarray(mat(fs.getNode("image_size"))).ravel()[:2])
    fs.release()
    return K, D, size


def _read_mapping(text: str, size=None):
    """``(K, D, size)`` from a JSON or YAML mapping, K and D None where absent, ``size``
    kept where the mapping has none."""
    import json

    import yaml

    try:
        d = json.loads(text)
    except ValueError:
        try:
            d = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise CalibrationError(f"the camera file is neither OpenCV FileStorage, JSON nor YAML: {exc}") from None
    if not isinstance(d, dict):
        raise CalibrationError("the camera file must be a mapping with camera_matrix and distortion_coefficients")
    K = next((_matrix(d[k]) for k in _K_KEYS if k in d), None)
    D = next((_matrix(d[k]) for k in _D_KEYS if k in d), None)
    if "image_width" in d and "image_height" in d:
        size = (int(d["image_width"]), int(d["image_height"]))
    elif "image_size" in d:
        size = tuple(int(x) for x in list(d["image_size"])[:2])
    return K, D, size


def _checked_camera(K, D, size) -> CameraModel:
    """The camera of a parsed file, or CalibrationError saying what is missing or wrong."""
    if K is None:
        raise CalibrationError(f"the camera file has no camera matrix (looked for {', '.join(_K_KEYS)})")
    if D is None:
        raise CalibrationError(f"the camera file has no distortion coefficients (looked for {', '.join(_D_KEYS)})")
    K = np.asarray(K, dtype=np.float64)
    D = np.asarray(D, dtype=np.float64).ravel()
    if K.size != 9 or not np.all(np.isfinite(K)):
        raise CalibrationError(f"the camera matrix must be 3x3 finite numbers, got {K.size} values")
    K = K.reshape(3, 3)
    if not (K[0, 0] > 0 and K[1, 1] > 0 and abs(K[2, 2] - 1) < 1e-9 and K[2, 0] == 0 and K[2, 1] == 0):
        raise CalibrationError("the camera matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
    if D.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(D)):
        raise CalibrationError(f"expected 4, 5, 8, 12 or 14 distortion coefficients, got {D.size}")
    if D.size > 5 and np.any(D[5:] != 0):
        raise CalibrationError("only the 5-coefficient model (k1 k2 p1 p2 k3) is supported; the file uses more")
    if size is None or len(size) != 2 or min(size) < 16:
        raise CalibrationError("the camera file must give the image size (image_width and image_height)")
    return CameraModel(K, np.concatenate([D[:5], np.zeros(5 - min(D.size, 5))]), (int(size[0]), int(size[1])))


# An imported camera's uncertainty was not measured here. Its measurements take a
# stated default instead of none: the camera model is taken to be wrong by
# r = max(the plane image's RMS reprojection error, IMPORTED_MIN_RMS_PX) anywhere in
# the field, which is a registration error of r px and, at the field's edge, a scale
# error of r / (half the image diagonal).
IMPORTED_MIN_RMS_PX = 0.1


def imported_uncertainty(rms_px: float | None, image_size: tuple[int, int]) -> dict:
    """The stated default uncertainty of an imported camera (see above): the record's
    ``calibration_uncertainty``, ``known: False``."""
    r = max(float(rms_px) if rms_px is not None and np.isfinite(rms_px) else 0.0, IMPORTED_MIN_RMS_PX)
    half_diag = 0.5 * float(np.hypot(*image_size))
    return {
        "known": False,
        "reason": "imported camera: the standard deviations of its parameters were not measured here",
        "position_u_px": r,
        "scale_rel_u": r / half_diag,
        "basis": (
            f"stated default: the camera model taken to be wrong by {r:.3g} px anywhere in the field (the larger of the "
            f"plane image's RMS reprojection error and {IMPORTED_MIN_RMS_PX} px): a registration uncertainty of {r:.3g} px "
            f"and a relative scale uncertainty of {r:.3g} px / {half_diag:.0f} px (half the image diagonal)"
        ),
    }


def _imported_record(camera: CameraModel, plane: PlanePose, mm_per_px: float, extra: dict) -> dict:
    K = camera.camera_matrix
    rec = {
        "kind": "imported",
        "image_size": [int(camera.image_size[0]), int(camera.image_size[1])],
        "camera_matrix": K.tolist(),
        "dist_coeffs": [float(x) for x in camera.dist_coeffs[:5]],
        "plane": {"rvec": [float(x) for x in plane.rvec], "tvec": [float(x) for x in plane.tvec],
                  "camera_height_mm": float(plane.camera_height_mm)},
        "mm_per_px": float(mm_per_px),
        # nobody measured the imported camera's uncertainty here: not zero, unknown
        "std_deviations": None,
        "per_image": [],
        "rejected_images": [],
        "fixed_distortion": [],
    }
    rec.update(extra)
    rec["calibration_uncertainty"] = imported_uncertainty(rec.get("rms_reprojection_px"), camera.image_size)
    return rec


def imported_calibration(camera: CameraModel, plane_image: np.ndarray, target: dict) -> dict:
    """A calibration record from a camera calibrated elsewhere and a plane image of
    ``target``: the plane by ``solvePnP`` with the given camera (the ellipse-centre bias
    removed as in :func:`calibrate`). The camera's standard deviations are ``None``
    (unknown); the plane image's reprojection residuals are measured and reported."""
    spec = TargetSpec.from_dict(target)
    if _to_size(plane_image) != camera.image_size:
        w, h = _to_size(plane_image)
        raise CalibrationError(f"the plane image is {w}x{h}, the imported camera {camera.image_size[0]}x{camera.image_size[1]}")
    obs = _observe(plane_image, spec, "plane_image")
    if not obs.absolute and len(obs.object_mm) < spec.n_points:
        raise PlaneTargetNotFoundError(
            f"plane_image: it shows {len(obs.object_mm)} of the target's {spec.n_points} points; this target must be in view whole"
        )
    rv, tv, px = _solve_plane(camera, obs, spec.circular)
    e = _errors(px, obs.object_mm, camera, rv, tv)
    rep = ImageReport.from_residuals("plane_image", obs, px, e)
    plane = PlanePose(rv, tv).raised(-spec.plate_thickness_mm)
    return _imported_record(camera, plane, _mm_per_px_at_centre(camera, plane), {
        "lens": "pinhole",
        "target": spec.to_dict(),
        "plane_target": spec.to_dict(),
        "target_type": spec.type,
        "plate_thickness_mm": float(spec.plate_thickness_mm),
        "plane_image_report": rep.to_dict(),
        "rms_reprojection_px": rep.rms_reprojection_px,
        "mean_reprojection_px": rep.mean_reprojection_px,
        "coverage": coverage_map([rep], camera.image_size),
        "rejected_points": _flagged_points([rep], rep.rms_reprojection_px),
    })


def telecentric_calibration(mm_per_px: float, image_size: tuple[int, int]) -> dict:
    """A calibration record for a telecentric lens known by its scale: a distortion-free
    pinhole :data:`TELECENTRIC_DISTANCE_MM` away looking straight down, the plane's
    origin at the image centre, x to the right and y down."""
    s = float(mm_per_px)
    if not (np.isfinite(s) and 1e-5 <= s <= 100.0):
        raise CalibrationError(f"mm_per_px must be within 1e-5 ... 100, got {mm_per_px}")
    w, h = (int(image_size[0]), int(image_size[1]))
    if min(w, h) < 16:
        raise CalibrationError(f"image size {w}x{h} is too small")
    f = TELECENTRIC_DISTANCE_MM / s
    cx, cy = (w - 1) / 2, (h - 1) / 2
    cam = CameraModel(np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]]), np.zeros(5), (w, h))
    plane = PlanePose(np.zeros(3), np.array([0.0, 0.0, TELECENTRIC_DISTANCE_MM]))
    return _imported_record(cam, plane, s, {
        "lens": "telecentric",
        "target": {"type": "telecentric_scale", "mm_per_px": s},
        "target_type": "telecentric_scale",
        "plate_thickness_mm": 0.0,
        "rms_reprojection_px": None,
        "mean_reprojection_px": None,
    })
