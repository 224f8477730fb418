"""How far to trust the fusion's covariance, per cue source.

The fused covariance assumes that a source's masks and boundaries err only as their residuals say. They do not
(a learned mask that is blobby near the rim errs the same way in every view), so each source's top covariance is
scaled by k^2, where k makes the squared Mahalanobis distances of the tops from the truth follow the chi-square
of 3 degrees of freedom at its median. k is fitted per source and number of views on rendered scenes used for
tuning only
(`bench/tube_finder.py --views K --fit-sigma DIR`) and stored with its provenance in
data/tube_finder/sigma_scale.yaml; a source without an entry keeps k = 1.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from calib.files import load_mapping

SIGMA_SCALE_FILE = Path(__file__).resolve().parents[2] / "data" / "tube_finder" / "sigma_scale.yaml"
TOP = slice(0, 3)  # the top centre's block of the fit's parameters (grasp.tubes.multiview.PARAMETERS)
COVERAGE_LEVELS = (0.5, 0.9)  # the probability ellipsoids whose coverage the calibration reports


def mahalanobis_squared(error_m, covariance_m2) -> float:
    """e^T C^-1 e of a top's error vector (3, m) under its top covariance (3 x 3, m^2); inf when C is singular."""
    try:
        return float(np.asarray(error_m) @ np.linalg.solve(covariance_m2, np.asarray(error_m)))
    except np.linalg.LinAlgError:
        return float("inf")


def fit_sigma_scale(distances_squared) -> float:
    """k such that the squared distances divided by k^2 have the chi-square(3) median; 1 for no data."""
    d2 = np.asarray([d for d in distances_squared if np.isfinite(d)], dtype=float)
    if d2.size == 0:
        return 1.0
    return float(np.sqrt(np.median(d2) / chi2.ppf(0.5, 3)))


def coverage(distances_squared, levels=COVERAGE_LEVELS) -> dict:
    """For each probability level p, the share (%) of tops inside their p-ellipsoid (ideal: 100 p)."""
    d2 = np.asarray(distances_squared, dtype=float)
    return {p: 100.0 * float(np.mean(d2 <= chi2.ppf(p, 3))) if d2.size else float("nan") for p in levels}


def load_sigma_scales(path=SIGMA_SCALE_FILE) -> dict:
    """{source: [k for 1 view, 2 views, ...]} from the shipped file ({} when it is absent)."""
    if not Path(path).is_file():
        return {}
    data = load_mapping(path, "fusion sigma scales")
    return {str(name): [float(k) for k in entry["k_by_views"]] for name, entry in data.get("sources", {}).items()}


def scale_for(scales: dict, source: str, views: int) -> float:
    """k of a cue source fused from `views` views (the last fitted count's k beyond it; 1 for an unknown source)."""
    ks = scales.get(source)
    return ks[min(views, len(ks)) - 1] if ks else 1.0


def scaled(estimate, k: float):
    """The estimate (grasp.tubes.multiview.TubeEstimate) with its covariance times k^2 and its sigmas times k."""
    if k == 1.0 or estimate.covariance is None:
        return estimate
    return replace(estimate, covariance=estimate.covariance * k * k,
                   sigma_horizontal_m=estimate.sigma_horizontal_m * k, sigma_vertical_m=estimate.sigma_vertical_m * k)
