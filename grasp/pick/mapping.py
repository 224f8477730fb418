"""Tube tops from the camera frame to the robot base, with their uncertainty.

p_base = T_base_ee(q_capture) . T_ee_cam . p_cam. The uncertainty combines two independent parts, both as 3x3
covariances in the base frame (m^2):
- the calibration's 1-sigma of T_ee_cam (translation sigma_t and rotation sigma_r, per axis of the flange frame):
  a point at p_ee in the flange frame moves by dt + dtheta x p_ee, so Sigma_ee = diag(sigma_t^2) +
  [p_ee]x diag(sigma_r^2) [p_ee]x^T, turned into the base frame by R_base_ee;
- the detection's own: laterally the point footprint z / fx over the square root of the top's point count (the
  circle centre averages them), along the optical axis the D435's single-pixel depth RMS z^2 . s / (fx . b) with
  subpixel s = 0.08 px and baseline b = 50 mm (the top's height is the median of its points but they share the
  sensor's bias); turned into the base frame by R_base_cam.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp.depth.camera import Intrinsics
from grasp.tubes.tops import TubeTop

D435_SUBPIXEL_PX = 0.08
D435_BASELINE_M = 0.050


@dataclass(frozen=True)
class DetectedTube:
    """A tube top in the base frame: index in the frame's detections, top centre (m), radius (m), the 1-sigma of
    the top centre along the base axes and horizontally (largest axis of the xy covariance), confidence, and the
    camera-frame top it came from."""

    index: int
    top_base_m: np.ndarray
    radius_m: float
    sigma_base_m: np.ndarray
    sigma_xy_m: float
    confidence: float
    top: TubeTop

    @property
    def name(self) -> str:
        """Its name in the collision scene and in the log."""
        return f"tube_{self.index}"

    def as_dict(self) -> dict:
        """Plain numbers for the JSON log (metres)."""
        return {"index": self.index, "top_base_m": [round(float(v), 5) for v in self.top_base_m],
                "radius_m": round(self.radius_m, 5), "sigma_base_m": [round(float(v), 5) for v in self.sigma_base_m],
                "sigma_xy_m": round(self.sigma_xy_m, 5), "confidence": round(self.confidence, 3)}


def _cross_matrix(v) -> np.ndarray:
    """[v]x, the matrix of the cross product with v."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def calibration_covariance(p_ee, R_base_ee, sigma_translation_m, sigma_rotation_rad) -> np.ndarray:
    """Base-frame covariance (m^2) of a flange-frame point p_ee (m) from the mount's 1-sigma errors."""
    lever = _cross_matrix(p_ee)
    sigma_ee = np.diag(np.square(sigma_translation_m)) + lever @ np.diag(np.square(sigma_rotation_rad)) @ lever.T
    return R_base_ee @ sigma_ee @ R_base_ee.T


def detection_covariance(top: TubeTop, intrinsics: Intrinsics, R_base_cam) -> np.ndarray:
    """Base-frame covariance (m^2) of a detected top centre: from the point footprint and the D435 depth noise, or
    for a top found from its silhouette, a pixel across the view and its height's 1-sigma along its axis."""
    z = float(top.centre_cam_m[2])
    if top.height_sigma_m is not None:
        lateral = z / intrinsics.fx
        axis = R_base_cam @ top.normal_cam
        return lateral ** 2 * (np.eye(3) - np.outer(axis, axis)) + top.height_sigma_m ** 2 * np.outer(axis, axis)
    lateral = z / intrinsics.fx / np.sqrt(max(top.points, 1))
    axial = z ** 2 * D435_SUBPIXEL_PX / (intrinsics.fx * D435_BASELINE_M)
    return R_base_cam @ np.diag([lateral ** 2, lateral ** 2, axial ** 2]) @ R_base_cam.T


def tops_in_base(tops: list[TubeTop], T_base_ee, T_ee_cam, intrinsics: Intrinsics, sigma_translation_m,
                 sigma_rotation_rad) -> list[DetectedTube]:
    """Each top mapped to the base frame with its 1-sigma (calibration and detection combined)."""
    T_base_cam = T_base_ee @ T_ee_cam
    out = []
    for index, top in enumerate(tops):
        p_ee = T_ee_cam[:3, :3] @ top.centre_cam_m + T_ee_cam[:3, 3]
        covariance = (calibration_covariance(p_ee, T_base_ee[:3, :3], sigma_translation_m, sigma_rotation_rad)
                      + detection_covariance(top, intrinsics, T_base_cam[:3, :3]))
        top_base = T_base_cam[:3, :3] @ top.centre_cam_m + T_base_cam[:3, 3]
        sigma_xy = float(np.sqrt(np.linalg.eigvalsh(covariance[:2, :2]).max()))
        out.append(DetectedTube(index, top_base, float(top.radius_m), np.sqrt(np.diag(covariance)), sigma_xy,
                                float(top.confidence), top))
    return out
