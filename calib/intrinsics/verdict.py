"""The quality verdict of an intrinsics fit: a calibration that fails it is not written as a camera file.

A fit fails when its RMS reprojection error exceeds `MAX_RMS_PX` (a good corner detector on a flat board leaves
0.1-0.4 px; several pixels mean wrong correspondences, a wrong board or a moving camera), or when the focal length
is known to worse than `MAX_RELATIVE_FOCAL_SIGMA` (1-sigma over value): such a model cannot be trusted to project,
whatever its RMS. It fails too when the model is no lens by `calib.camera_plausibility` (e.g. a rational
distortion that folds back before the image corners, which views that miss the corners leave free): every
command would refuse the camera file.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from calib.camera_plausibility import implausibility

MAX_RMS_PX = 1.0
MAX_RELATIVE_FOCAL_SIGMA = 0.01


@dataclass(frozen=True)
class Verdict:
    """`passed` and, when not, one sentence per failed criterion."""

    passed: bool
    failures: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"passed": self.passed, "failures": list(self.failures),
                "limits": {"rms_px": MAX_RMS_PX, "relative_focal_sigma": MAX_RELATIVE_FOCAL_SIGMA}}


def fit_verdict(result) -> Verdict:
    """Judge a `ZhangResult` against MAX_RMS_PX, MAX_RELATIVE_FOCAL_SIGMA and the camera plausibility check."""
    failures = []
    if not result.rms_px <= MAX_RMS_PX:
        failures.append(f"RMS reprojection error {result.rms_px:.2f} px exceeds {MAX_RMS_PX:g} px")
    for name, index in (("fx", 0), ("fy", 1)):
        focal = result.camera_matrix[index, index]
        sigma = result.std_devs.get(name, 0.0)
        if not sigma <= MAX_RELATIVE_FOCAL_SIGMA * abs(focal):
            failures.append(f"{name} is known only to +-{sigma / abs(focal):.1%} "
                            f"(limit {MAX_RELATIVE_FOCAL_SIGMA:.0%})")
    cause = implausibility(result.camera_matrix, result.dist_coeffs, result.image_size_px)
    if cause:
        failures.append(f"the fitted model is no lens: {cause}")
    return Verdict(not failures, failures)
