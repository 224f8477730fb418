"""Inputs that are well-formed but wrong in meaning: other readings of the poses, and intrinsics of another camera.

Pose conventions. The same numbers can be read another way and still pass every form check: quaternions w first,
rotation blocks transposed, every pose inverted (T_ee_base for T_base_ee, T_board_cam for T_cam_board), rvec
rotation vectors in degrees (tcp_pose ones are refused as read: longer than pi), or the other `--setup`.
`check_conventions` solves each reading that changes the poses and measures how well it closes the chain: with the
half-turned board orders chosen for that reading and the views that disagree with its consensus dropped, Tsai-Lenz
and the spread of Y_i = A_i X C_i (RMS, mm and deg) over the agreeing views and over all views. Another reading
fails the verdict when it is `BETTER_BY` times better in both measures over at least `MOST_VIEWS` as many agreeing
views, or when more views agree with it, it is within `AS_GOOD` over them and `BETTER_BY` times better over all
views (a mistake in the entries of one form only).

Inverting the robot poses and swapping `--setup` give the same A_i (`calib.handeye.chain.robot_side`), so the chain
cannot tell them apart. The name follows the frame on the flange, which is the one near its origin: of X and Y of
that reading, the shorter translation belongs to the flange (eye-in-hand: X = T_ee_cam; eye-to-hand: Y = T_ee_board).
When that agrees with the given --setup, the poses are inverted; otherwise the set-up is the other one. Inverting the
robot side and the camera poses together only swaps X and Y, so both inverting readings fit and both are named.

Intrinsics. `check_intrinsics` fits K with k1, k2 to the hand-eye views themselves (OpenCV calibrateCamera, started
from the file's K without distortion) and fails when the file's intrinsics reproject the board far worse per view
than that fit and than the file's own record (`REPROJECTION_RATIO`, above `REPROJECTION_FLOOR_PX`), or when the views
give a focal length more than `FOCAL_TOLERANCE` and `FOCAL_SIGMAS` standard deviations from the file's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import cv2
import numpy as np

from calib.handeye.board_poses import choose_consistent_orders
from calib.handeye.chain import SETUPS, pose_deviations, robot_side
from calib.handeye.closed_form import solve_closed_form
from calib.handeye.pose_file import PoseConvention, camera_pose_readings, robot_pose_readings
from calib.handeye.robust import find_chain_outliers, quiet_opencv
from calib.transforms import orthonormality_error

BETTER_BY = 3.0
MOST_VIEWS, AS_GOOD = 0.8, 1.5
ROBUST_TRIALS = 24
SAME_POSE_TOLERANCE = 1e-12
REPROJECTION_RATIO, REPROJECTION_FLOOR_PX = 3.0, 0.5
FOCAL_TOLERANCE, FOCAL_SIGMAS = 0.02, 5.0
MIN_VIEWS_FOR_FIT = 4

# tcp_pose rotation vectors in degrees are refused as read (longer than pi), so only rvec gets that reading
ROBOT_READINGS = (
    (PoseConvention(quaternion_wxyz=True), "as quaternions in w, x, y, z order"),
    (PoseConvention(transposed=True), "with their rotation matrices transposed"),
)
ROBOT_INVERTED = "as T_ee_base, the inverse of the flange pose T_base_ee"
CAMERA_READINGS = (
    (PoseConvention(rotvec_degrees=True), "as rotation vectors in degrees"),
    *ROBOT_READINGS,
    (PoseConvention(inverted=True), "as T_board_cam, the inverse of the board pose T_cam_board"),
)


def _residual(mm: float, deg: float) -> str:
    return f"{mm:.3g} mm / {deg:.3g} deg"


@dataclass(frozen=True)
class ReadingFit:
    """One reading of the inputs solved by Tsai-Lenz: the file it concerns, how it reads the numbers, the spread of
    the board pose through the chain (RMS over the views that agree, mm and deg; infinite when the solve failed) and
    how many of the views agree."""

    file: str
    subject: str
    reading: str
    translation_rms_mm: float
    rotation_rms_deg: float
    views: int
    total: int
    all_translation_rms_mm: float
    all_rotation_rms_deg: float
    inverts: str = ""

    def residual(self) -> str:
        """The spread as 'MM mm / DEG deg', with the views it covers when some disagree."""
        views = "" if self.views == self.total else f" over {self.views} of {self.total} views"
        return _residual(self.translation_rms_mm, self.rotation_rms_deg) + views

    def gain_over(self, other: ReadingFit, all_views=False) -> float:
        """How many times better this reading closes the chain than `other`, in the worse of the two measures, over
        the views that agree with each (or over all views)."""
        if all_views:
            return min(other.all_translation_rms_mm / max(self.all_translation_rms_mm, 1e-12),
                       other.all_rotation_rms_deg / max(self.all_rotation_rms_deg, 1e-12))
        return min(other.translation_rms_mm / max(self.translation_rms_mm, 1e-12),
                   other.rotation_rms_deg / max(self.rotation_rms_deg, 1e-12))

    def fits_better_than(self, other: ReadingFit) -> bool:
        """`BETTER_BY` times better over at least `MOST_VIEWS` as many agreeing views; or with more views agreeing,
        nearly as good over them (`AS_GOOD`) and `BETTER_BY` times better over all views (a mistake in the entries
        of one form only: those views disagree with the given reading)."""
        gain = self.gain_over(other)
        if gain >= BETTER_BY and self.views >= MOST_VIEWS * other.views:
            return True
        return self.views > other.views and gain >= 1 / AS_GOOD and self.gain_over(other, True) >= BETTER_BY

    def as_record(self) -> dict:
        return {"file": self.file, "reading": self.reading, "translation_rms_mm": round(self.translation_rms_mm, 4),
                "rotation_rms_deg": round(self.rotation_rms_deg, 5), "views": self.views}


@dataclass(frozen=True)
class ConventionVerdict:
    """The given reading, every other reading tried, and the seconds the check took."""

    given: ReadingFit
    others: tuple
    seconds: float

    @property
    def fitting(self) -> list:
        """The other readings that fit better than the given one (`ReadingFit.fits_better_than`), best first."""
        better = [fit for fit in self.others if fit.fits_better_than(self.given)]
        return sorted(better, key=lambda fit: -fit.gain_over(self.given))

    @property
    def passed(self) -> bool:
        return not self.fitting

    @property
    def message(self) -> str:
        """One line: which reading fits and how well, against the given one (empty when passed). Inverting the robot
        side and the camera poses together only swaps X and Y (Y^-1 = C^-1 X^-1 A^-1), so when one of the two
        inverting readings fits, the other fits as well and is named too."""
        if not self.fitting:
            return ""
        best, *rest = self.fitting
        line = f"{best.file}: the {best.subject} fit {best.reading} (residual {best.residual()})"
        twins = [fit for fit in rest if best.inverts and fit.inverts and fit.inverts != best.inverts]
        if twins:
            line += (f", or equally the {twins[0].subject} {twins[0].reading} ({twins[0].residual()}; inverting both "
                     "only swaps X and Y)")
        return line + f", not as given ({self.given.residual()})"

    def summary(self) -> str:
        """One line for the console: the given reading's spread and that of the other reading nearest to it over
        all views."""
        line = f"pose conventions: as given {self.given.residual()} through the chain"
        if self.others:
            nearest = max(self.others, key=lambda fit: fit.gain_over(self.given, all_views=True))
            line += f"; nearest other reading ({nearest.subject} {nearest.reading}) {nearest.residual()}"
        return line + f" ({len(self.others)} other readings, {self.seconds:.2f} s)"

    def as_record(self) -> dict:
        return {"check": "pose conventions", "passed": self.passed, "seconds": round(self.seconds, 3),
                "given": self.given.as_record(), "others": [fit.as_record() for fit in self.others]}


def _rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def _chain_spread(A, C, turn):
    """(mm, deg, views, all mm, all deg, X, Y) of one reading: the half-turned board orders chosen for its A, the
    views that disagree with the consensus dropped (`calib.handeye.robust.find_chain_outliers` on `ROBUST_TRIALS`
    sets of views, so that a few wrong views do not decide), Tsai-Lenz on the others, the RMS deviation over them
    and over all views."""
    if turn is not None:
        turned, _ = choose_consistent_orders(A, C, turn)
        C = [c @ turn if t else c for c, t in zip(C, turned)]
    outliers = set(find_chain_outliers(A, C, trials=ROBUST_TRIALS))
    agree = [i for i in range(len(A)) if i not in outliers]
    try:
        with quiet_opencv():
            X = solve_closed_form([A[i] for i in agree], [C[i] for i in agree], "TSAI")
    except cv2.error:
        return np.inf, np.inf, 0, np.inf, np.inf, None, None
    if not np.all(np.isfinite(X)) or orthonormality_error(X[:3, :3]) > 1e-6:
        return np.inf, np.inf, 0, np.inf, np.inf, None, None
    Y, mm, deg = pose_deviations([A[i] for i in agree], X, [C[i] for i in agree])
    _, all_mm, all_deg = pose_deviations(A, X, C, Y)
    return _rms(mm), _rms(deg), len(agree), _rms(all_mm), _rms(all_deg), X, Y


def _same(poses, other) -> bool:
    return all(np.abs(a - b).max() <= SAME_POSE_TOLERANCE for a, b in zip(poses, other))


def _board_in_front(camera_poses) -> bool:
    """Whether every board lies in front of its camera (z > 0 in the camera frame), as a T_cam_board must."""
    return all(C[2, 3] > 0 for C in camera_poses)


def _other_setup(setup: str) -> str:
    return next(s for s in SETUPS if s != setup)


def check_conventions(names, poses_path, setup, board_poses=None, turn=None, camera_poses_path=None
                      ) -> ConventionVerdict:
    """Solve every reading of the pose files that changes the poses and judge them (see the module docstring).

    names: the views, in the order of `board_poses` (T_cam_board per view from the images, as detected) or, without
    them, the names to read from `camera_poses_path`; turn: the board's half turn (T_board_turned) when its corner
    order is ambiguous, else None. The files must already read as documented. A reading of the camera poses that
    puts a board behind its camera is not tried.
    """
    start = time.perf_counter()
    given_robot, *robot_readings = [[poses[n] for n in names] for poses in
                                    robot_pose_readings(poses_path, [c for c, _ in ROBOT_READINGS])]
    camera_readings = []
    if board_poses is not None:
        given_camera = list(board_poses)
    else:
        given_camera, *camera_readings = [[poses[n] for n in names] for poses in
                                          camera_pose_readings(camera_poses_path, [c for c, _ in CAMERA_READINGS])]

    def fit(file, subject, reading, robot, camera, chain_setup=setup, inverts=""):
        mm, deg, views, all_mm, all_deg, X, Y = _chain_spread([robot_side(T, chain_setup) for T in robot], camera,
                                                              turn)
        return ReadingFit(str(file), subject, reading, mm, deg, views, len(names), all_mm, all_deg, inverts), X, Y

    given, *_ = fit(poses_path, "poses", "as given", given_robot, given_camera)
    others = []
    for robot, (_, reading) in zip(robot_readings, ROBOT_READINGS):
        if not _same(robot, given_robot):
            others.append(fit(poses_path, "poses", reading, robot, given_camera)[0])
    other_setup = _other_setup(setup)
    swapped, X, Y = fit(poses_path, "poses", f"with --setup {other_setup}", given_robot, given_camera, other_setup,
                        "robot")
    if X is not None and (np.linalg.norm(X[:3, 3]) < np.linalg.norm(Y[:3, 3])) == (setup == "eye-in-hand"):
        swapped = replace(swapped, reading=ROBOT_INVERTED)
    others.append(swapped)
    for camera, (convention, reading) in zip(camera_readings, CAMERA_READINGS):
        if not _same(camera, given_camera) and _board_in_front(camera):
            inverts = "camera" if convention.inverted else ""
            others.append(fit(camera_poses_path, "camera poses", reading, given_robot, camera, inverts=inverts)[0])
    return ConventionVerdict(given, tuple(others), time.perf_counter() - start)


@dataclass(frozen=True)
class IntrinsicsVerdict:
    """The file's intrinsics against the hand-eye views: the median per-view board reprojection RMS (px) with the
    file, as its record reports it (None: no record) and with intrinsics fitted to these views (None: no fit), the
    focal lengths (px, the mean of fx and fy) of the file and of the fit with its standard deviation, the failures."""

    file: str
    median_rms_px: float
    recorded_rms_px: float | None
    fitted_rms_px: float | None
    file_focal_px: float
    fitted_focal_px: float | None
    fitted_focal_sigma_px: float | None
    failures: tuple
    seconds: float

    @property
    def passed(self) -> bool:
        return not self.failures

    @property
    def message(self) -> str:
        return f"{self.file}: the intrinsics do not fit these images: {'; '.join(self.failures)}" if self.failures \
            else ""

    def summary(self) -> str:
        line = f"intrinsics: board reprojection median {self.median_rms_px:.3f} px per view"
        if self.fitted_rms_px is not None:
            line += (f" ({self.fitted_rms_px:.3f} px and fx {self.fitted_focal_px:.1f} px with intrinsics fitted to "
                     f"these views, the file {self.file_focal_px:.1f} px)")
        return line

    def as_record(self) -> dict:
        def rounded(value):
            return None if value is None else round(float(value), 4)
        return {"check": "intrinsics", "passed": self.passed, "median_rms_px": rounded(self.median_rms_px),
                "recorded_rms_px": rounded(self.recorded_rms_px), "fitted_rms_px": rounded(self.fitted_rms_px),
                "file_focal_px": rounded(self.file_focal_px), "fitted_focal_px": rounded(self.fitted_focal_px),
                "fitted_focal_sigma_px": rounded(self.fitted_focal_sigma_px), "failures": list(self.failures),
                "seconds": round(self.seconds, 3)}


def _fit_intrinsics(views, camera):
    """(median per-view RMS px, focal px, its sigma px) of K with k1, k2 fitted to the views, or None."""
    if len(views) < MIN_VIEWS_FOR_FIT:
        return None
    flags = cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    try:
        with quiet_opencv():
            _, K, _, _, _, sigmas, _, per_view = cv2.calibrateCameraExtended(
                [v.object_points_m.astype(np.float32) for v in views],
                [v.image_points_px.astype(np.float32).reshape(-1, 1, 2) for v in views],
                tuple(camera.image_size_px), camera.camera_matrix.copy(), np.zeros(5), flags=flags)
    except cv2.error:
        return None
    return float(np.median(per_view)), float(np.mean(np.diag(K)[:2])), float(np.hypot(*sigmas.ravel()[:2]) / 2)


def check_intrinsics(views, camera, per_view_rms_px, path) -> IntrinsicsVerdict:
    """Judge the camera file against the board views (see the module docstring); `per_view_rms_px` are the
    views' PnP RMS (px) with the file's intrinsics."""
    start = time.perf_counter()
    median = float(np.median(per_view_rms_px))
    file_focal = float(np.mean(np.diag(camera.camera_matrix)[:2]))
    fitted = _fit_intrinsics(views, camera)
    fitted_rms, focal, sigma = fitted if fitted is not None else (None, None, None)
    failures = []
    expected = max(v for v in (fitted_rms, camera.rms_px, 0.0) if v is not None)
    if median > REPROJECTION_FLOOR_PX and median > REPROJECTION_RATIO * expected:
        sources = [f"its record {camera.rms_px:.3g} px" if camera.rms_px is not None else "it records no RMS"]
        if fitted_rms is not None:
            sources.append(f"intrinsics fitted to these views {fitted_rms:.3g} px")
        failures.append(f"the board reprojects with a median {median:.3g} px per view ({', '.join(sources)})")
    if focal is not None:
        change = focal / file_focal - 1
        if abs(change) > FOCAL_TOLERANCE and abs(focal - file_focal) > FOCAL_SIGMAS * sigma:
            failures.append(f"these views give a focal length of {focal:.1f} px (+-{sigma:.1f}), the file "
                            f"{file_focal:.1f} px ({change * 100:+.1f} %)")
    return IntrinsicsVerdict(str(path), median, camera.rms_px, fitted_rms, file_focal, focal, sigma, tuple(failures),
                             time.perf_counter() - start)
