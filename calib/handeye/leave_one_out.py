"""Leave-one-out prediction: how well each method predicts a view it did not see.

For every view i, each closed-form method and the refinement are solved on the other views; the held-out view is
then predicted through its *measured* robot pose, Y = A_i X C_i: its corners reprojected (RMS px, when there are
corners) and its board pose compared with the one PnP (or the other detector) measured (mm, deg; the deviation of
A_i X C_i from Y, as in `calib.handeye.chain.pose_deviations`). The table is the RMS over the held-out views. It is
the number that tells whether a refinement generalises or only fits its own data.

The same refits give each method's leave-one-out (jackknife) standard error of X, the sampling spread of X over the
views: with d_i the deviation of X fitted without view i (rotation about X's axes, rad; translation in X's parent
frame, m), sqrt((n-1)/n sum_i (d_i - mean d)^2) per axis. It is what the refinement's 1-sigma should match.
"""

from __future__ import annotations

import gtsam
import numpy as np

from calib.handeye.chain import pose_deviations
from calib.handeye.closed_form import board_from_x, compare_methods
from calib.handeye.robust import chain_residuals_px

REFINED = "refined"
WORSE_MARGIN = 1.02


def _held_out_errors(A, C, view, camera, X, Y):
    _, mm, deg = pose_deviations([A], X, [C], Y)
    px = float(chain_residuals_px([A], X, Y, [view], camera)[0]) if view is not None else None
    return px, float(mm[0]), float(deg[0])


def x_deviation(X, reference) -> np.ndarray:
    """[rotation about the reference's axes (rad, 3), translation in X's parent frame (m, 3)] of X from reference."""
    rotation = gtsam.Rot3(reference[:3, :3]).localCoordinates(gtsam.Rot3(X[:3, :3]))
    return np.concatenate([rotation, X[:3, 3] - reference[:3, 3]])


def jackknife_sigma(held_out_X) -> tuple[np.ndarray, np.ndarray]:
    """(translation m, rotation rad), per axis: the jackknife standard error of X from its n leave-one-out fits."""
    deviations = np.array([x_deviation(X, held_out_X[0]) for X in held_out_X])
    n = len(deviations)
    spread = np.sqrt((n - 1) / n * np.sum((deviations - deviations.mean(axis=0)) ** 2, axis=0))
    return spread[3:], spread[:3]


def leave_one_out(A_list, C_list, views, camera, refine_on) -> dict:
    """{method: {"reprojection_rms_px" (or None), "translation_rms_mm", "rotation_rms_deg", "per_view": [...],
    "jackknife_sigma_translation_m", "jackknife_sigma_rotation_rad" (per axis, see `jackknife_sigma`)}}.

    `refine_on(indices)` returns the refined (X, Y) from the views at `indices`; views/camera are None for pose-only
    data. A closed-form method that fails on some subset is left out of the table.
    """
    n = len(A_list)
    errors, held_out_X = {}, {}
    for i in range(n):
        train = [j for j in range(n) if j != i]
        A_train, C_train = [A_list[j] for j in train], [C_list[j] for j in train]
        fits = {name: (entry["X"], board_from_x(A_train, entry["X"], C_train))
                for name, entry in compare_methods(A_train, C_train).items() if entry is not None}
        fits[REFINED] = refine_on(train)
        view = views[i] if views is not None else None
        for name, (X, Y) in fits.items():
            errors.setdefault(name, []).append(_held_out_errors(A_list[i], C_list[i], view, camera, X, Y))
            held_out_X.setdefault(name, []).append(X)
    table = {}
    for name, rows in errors.items():
        if len(rows) < n:
            continue
        sigma_translation, sigma_rotation = jackknife_sigma(held_out_X[name])
        px, mm, deg = (np.array(column, dtype=float) if column[0] is not None else None for column in zip(*rows))
        table[name] = {
            "reprojection_rms_px": None if px is None else float(np.sqrt(np.mean(px**2))),
            "translation_rms_mm": float(np.sqrt(np.mean(mm**2))),
            "rotation_rms_deg": float(np.sqrt(np.mean(deg**2))),
            "per_view": [{"px": None if px is None else float(p), "mm": float(m), "deg": float(d)}
                         for p, m, d in zip(px if px is not None else [None] * n, mm, deg)],
            "jackknife_sigma_translation_m": sigma_translation,
            "jackknife_sigma_rotation_rad": sigma_rotation,
        }
    return table


def refinement_predicts_worse(table) -> str | None:
    """A warning when the refinement predicts held-out views worse than the best closed-form method, else None."""
    refined = table.get(REFINED)
    closed = {k: v for k, v in table.items() if k != REFINED}
    if refined is None or not closed:
        return None
    keys = ["reprojection_rms_px"] if refined["reprojection_rms_px"] is not None else ["translation_rms_mm",
                                                                                          "rotation_rms_deg"]
    worse = []
    for key in keys:
        best_name = min(closed, key=lambda k: closed[k][key])
        if refined[key] > WORSE_MARGIN * closed[best_name][key]:
            worse.append(f"{key} {refined[key]:.3f} vs {best_name} {closed[best_name][key]:.3f}")
    if not worse:
        return None
    return ("the refinement predicts held-out views worse than a closed-form method (" + "; ".join(worse) +
            "): its noise model may not fit this data; compare the leave-one-out table before using it")
