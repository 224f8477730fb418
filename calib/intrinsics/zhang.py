"""Zhang's calibration through OpenCV's calibrateCameraExtended, with iterative rejection of outlier views.

Outlier rule (documented in the README): after each solve, the worst view is rejected when its RMS reprojection
error exceeds both `OUTLIER_RATIO` x the median per-view RMS and `OUTLIER_FLOOR_PX`; the solve is then repeated,
until no view qualifies or only `MIN_VIEWS` remain. The floor keeps a set of uniformly good views (all near
0.1 px) from losing members to noise; the ratio adapts the rule to the data's own noise level.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import cv2
import numpy as np

from calib.detector_names import DISTORTION_MODEL_NAMES
from calib.errors import InputError
from calib.views import ObservedView

OUTLIER_RATIO = 3.0
OUTLIER_FLOOR_PX = 0.5
MIN_VIEWS = 4

DISTORTION_MODELS = {
    # name: (ROS distortion_model, OpenCV flags, number of coefficients kept)
    "plumb_bob": ("plumb_bob", 0, 5),
    "rational": ("rational_polynomial", cv2.CALIB_RATIONAL_MODEL, 8),
}
assert tuple(DISTORTION_MODELS) == DISTORTION_MODEL_NAMES


@dataclass(frozen=True)
class ModelOptions:
    """What the solver estimates: a distortion model and optional constraints."""

    distortion: str = "plumb_bob"
    fix_aspect: bool = False
    zero_tangential: bool = False
    fix_k3: bool = False

    def flags(self) -> int:
        if self.distortion not in DISTORTION_MODELS:
            raise InputError(f"unknown distortion model {self.distortion!r}; choose {', '.join(DISTORTION_MODELS)}")
        flags = DISTORTION_MODELS[self.distortion][1]
        if self.fix_aspect:
            flags |= cv2.CALIB_FIX_ASPECT_RATIO
        if self.zero_tangential:
            flags |= cv2.CALIB_ZERO_TANGENT_DIST
        if self.fix_k3:
            flags |= cv2.CALIB_FIX_K3
        return flags

    @property
    def ros_model(self) -> str:
        return DISTORTION_MODELS[self.distortion][0]

    @property
    def coefficient_count(self) -> int:
        return DISTORTION_MODELS[self.distortion][2]


@dataclass
class ViewFit:
    """One view after the solve: RMS (px), residual vectors (N x 2, detected minus projected, px), board pose."""

    view: ObservedView
    rms_px: float
    residuals_px: np.ndarray
    rvec: np.ndarray
    tvec_m: np.ndarray
    rejected: bool = False


@dataclass
class ZhangResult:
    """A camera model and its evidence. `std_devs` holds 1-sigma of fx, fy, cx, cy (px) and each coefficient."""

    image_size_px: tuple[int, int]
    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    rms_px: float
    options: ModelOptions
    std_devs: dict
    fits: list[ViewFit] = field(default_factory=list)

    @property
    def used(self) -> list[ViewFit]:
        return [f for f in self.fits if not f.rejected]

    @property
    def rejected(self) -> list[ViewFit]:
        return [f for f in self.fits if f.rejected]


def _initial_guess(initial, options):
    """(K, dist, extra flags) for OpenCV from a solved model (K, dist) or None; the coefficients the options fix are
    zeroed (OpenCV keeps a fixed k3 at its guess)."""
    if initial is None:
        return None, None, 0
    K, dist = initial
    guess = np.zeros(options.coefficient_count)
    guess[: min(len(dist), guess.size)] = np.asarray(dist, dtype=np.float64)[: guess.size]
    if options.zero_tangential:
        guess[2:4] = 0.0
    if options.fix_k3 and guess.size > 4:
        guess[4] = 0.0
    return np.array(K, dtype=np.float64), guess, cv2.CALIB_USE_INTRINSIC_GUESS


_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 1e-7)


def _opencv_calibration(calibrate, views, image_size_px, options, initial):
    """Call an OpenCV calibration function (calibrateCamera or calibrateCameraExtended: the same Levenberg-Marquardt
    solve, the latter also returning 1-sigma values) on the views, with the options' flags and our criteria."""
    object_points = [v.object_points_m.astype(np.float32) for v in views]
    image_points = [v.image_points_px.astype(np.float32).reshape(-1, 1, 2) for v in views]
    K0, dist0, guess_flag = _initial_guess(initial, options)
    try:
        return calibrate(object_points, image_points, tuple(image_size_px), K0, dist0,
                         flags=options.flags() | guess_flag, criteria=_CRITERIA)
    except cv2.error as exc:
        raise InputError(f"OpenCV could not calibrate these views: {str(exc).strip().splitlines()[-1]}") from None


def _solve(views, image_size_px, options, initial=None):
    rms, K, dist, rvecs, tvecs, std_intr, _std_extr, per_view = _opencv_calibration(
        cv2.calibrateCameraExtended, views, image_size_px, options, initial)
    return rms, K, dist.ravel()[: options.coefficient_count], rvecs, tvecs, std_intr.ravel(), per_view.ravel()


def solve_model(views, image_size_px, options=ModelOptions()) -> tuple[np.ndarray, np.ndarray]:
    """The camera model (K 3 x 3 px, distortion coefficients) solved on all `views`, no view rejected: the same
    solve as calibrate_zhang's, bit for bit, without the 1-sigma values and per-view fits it adds (a third of its
    time on 24 views, three quarters on 100). For refits whose model alone is used, such as the cross-validation
    halves."""
    _, K, dist, *_ = _opencv_calibration(cv2.calibrateCamera, views, image_size_px, options, None)
    return K, dist.ravel()[: options.coefficient_count]


def _fit_view(view, K, dist, rvec, tvec) -> ViewFit:
    projected, _ = cv2.projectPoints(view.object_points_m, rvec, tvec, K, dist)
    residuals = view.image_points_px - projected.reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum(residuals**2, axis=1))))
    return ViewFit(view, rms, residuals, np.asarray(rvec).ravel(), np.asarray(tvec).ravel())


def _std_dev_table(std_intr, options) -> dict:
    names = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"]
    count = 4 + options.coefficient_count
    return {name: float(value) for name, value in zip(names[:count], std_intr[:count])}


def _worst_outlier(fits):
    rms = np.array([f.rms_px for f in fits])
    worst = int(np.argmax(rms))
    threshold = max(OUTLIER_RATIO * float(np.median(rms)), OUTLIER_FLOOR_PX)
    return worst if rms[worst] > threshold else None


def _pose_for_view(view, K, dist):
    ok, rvec, tvec = cv2.solvePnP(view.object_points_m, view.image_points_px, K, dist)
    return rvec, tvec


def calibrate_zhang(views, image_size_px, options=ModelOptions(), reject_outliers=True, initial=None) -> ZhangResult:
    """Calibrate a pinhole + Brown-Conrady camera from views of a planar board (pixels and metres).

    Rejects outlier views iteratively (see the module docstring). Rejected views keep a fit against the final
    model so that the report can show how far off they are. `initial` (K, dist), a model solved on similar views,
    starts the solver there instead of at OpenCV's own initial guess (same optimum, about a third fewer iterations).
    """
    views = list(views)
    if len(views) < MIN_VIEWS:
        raise InputError(
            f"only {len(views)} usable view(s); at least {MIN_VIEWS} are needed (15-25 recommended): add views"
        )
    active = list(views)
    rejected: list[ObservedView] = []
    while True:
        rms, K, dist, rvecs, tvecs, std_intr, _ = _solve(active, image_size_px, options, initial)
        fits = [_fit_view(v, K, dist, r, t) for v, r, t in zip(active, rvecs, tvecs)]
        worst = _worst_outlier(fits) if reject_outliers and len(active) > MIN_VIEWS else None
        if worst is None:
            break
        rejected.append(active.pop(worst))
    for view in rejected:
        rvec, tvec = _pose_for_view(view, K, dist)
        fit = _fit_view(view, K, dist, rvec, tvec)
        fit.rejected = True
        fits.append(fit)
    order = {v.name: i for i, v in enumerate(views)}
    fits.sort(key=lambda f: order[f.view.name])
    return ZhangResult(tuple(image_size_px), K, dist, float(rms), options, _std_dev_table(std_intr, options), fits)


def would_reject_a_view(result) -> bool:
    """Whether calibrate_zhang's outlier rule (module docstring) would reject a view of this solve."""
    used = result.used
    return len(used) > MIN_VIEWS and _worst_outlier(used) is not None


def concurrently(function, items) -> list:
    """[function(item) for item in items], in one thread per core: OpenCV releases the GIL while it calibrates."""
    items = list(items)
    with ThreadPoolExecutor(max_workers=max(1, min(len(items), os.cpu_count() or 1))) as pool:
        return list(pool.map(function, items))
