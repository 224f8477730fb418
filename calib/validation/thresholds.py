"""Verification thresholds, derived from the grasp tolerance.

The PGI fingers centre a 16 mm tube that arrives within `GRASP_TOLERANCE_M` of where the chain says it is. Half of
that is the calibration's budget (`CALIBRATION_BUDGET_M`, 1 mm); the other half is left to tube detection and the
robot. Every default below is a share of that budget, stated where the grasp happens: the tube top is about
`WORKING_DISTANCE_M` from the camera.

| check | default | derivation |
|---|---|---|
| chain excess, worst view RMS | 1.0 mm at the board | the whole budget in any single view |
| chain excess, RMS over all views | 0.5 mm at the board | half the budget on average |
| camera moved on the flange | 0.5 mm or 0.095 deg | half the budget; the angle moves a point at 0.3 m by 0.5 mm |
| board moved on the table | 0.5 mm or 0.095 deg | reported, not failed: the board does not enter the grasp |
| focal length changed | 0.17 % (about 1 px) | shifts the depth of a tube at 0.3 m by 0.5 mm |

The chain excess of a view is the part of its chain residual that a free board pose would not leave:
sqrt(chain RMS^2 - PnP RMS^2). It removes the corner detection noise (0.2 px is 0.15 mm at 0.45 m), which is no
calibration error, so the gate does not trip on noisy but well-calibrated views. The raw residuals (RMS and max
corner) are reported beside it. A change is reported only when it is also significant: above `SIGNIFICANCE` times
its own standard error (`FOCAL_SIGNIFICANCE` for the focal length). A moved board alone does not fail a check, since
T_base_tube does not depend on it; when the residuals fail, the diagnosis says whether the board or the camera
moved.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

GRASP_TOLERANCE_M = 0.002
CALIBRATION_BUDGET_M = GRASP_TOLERANCE_M / 2
WORKING_DISTANCE_M = 0.3
SIGNIFICANCE = 3.0
# The focal change's standard error is a leave-one-view-out jackknife over a handful of views (7 degrees of freedom
# for 8 views), whose t-distribution has heavy tails: 4.5 standard errors keep its false alarms near 0.3 %.
FOCAL_SIGNIFICANCE = 4.5


@dataclass(frozen=True)
class Thresholds:
    """Pass/fail limits of a verification (metres, radians, relative focal change)."""

    view_excess_m: float = CALIBRATION_BUDGET_M
    excess_rms_m: float = CALIBRATION_BUDGET_M / 2
    camera_shift_m: float = CALIBRATION_BUDGET_M / 2
    camera_rotation_rad: float = CALIBRATION_BUDGET_M / 2 / WORKING_DISTANCE_M
    board_shift_m: float = CALIBRATION_BUDGET_M / 2
    board_rotation_rad: float = CALIBRATION_BUDGET_M / 2 / WORKING_DISTANCE_M
    focal_change_relative: float = CALIBRATION_BUDGET_M / 2 / WORKING_DISTANCE_M

    def as_record(self) -> dict:
        """The thresholds as stored in a verification record (mm, deg, percent)."""
        values = asdict(self)
        return {
            "view_excess_mm": values["view_excess_m"] * 1000,
            "excess_rms_mm": values["excess_rms_m"] * 1000,
            "camera_shift_mm": values["camera_shift_m"] * 1000,
            "camera_rotation_deg": float(np.degrees(values["camera_rotation_rad"])),
            "board_shift_mm": values["board_shift_m"] * 1000,
            "board_rotation_deg": float(np.degrees(values["board_rotation_rad"])),
            "focal_change_percent": values["focal_change_relative"] * 100,
        }
