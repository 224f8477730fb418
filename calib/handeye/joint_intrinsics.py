"""Whether `calib handeye` refines the intrinsics with the chain, decided by the data, and the refined camera file.

Intrinsics from weak views (few, or none near the image corners) are often solved with a reduced model: k3 held,
the tangential terms zeroed; the principal point then absorbs the tangential distortion and tilts T_ee_cam. The
hand-eye views see the board elsewhere in the image, so together with the intrinsics' own evidence (their prior)
they may support more. The decision, unless the user forces it either way:
1. Two solves on all views: the chain with the intrinsics held (the fixed solution), and the joint one, where the
   intrinsics are an unknown with their calibration prior and every coefficient the intrinsics step held (standard
   deviation 0 in the camera file) is freed again (see `calib.handeye.refine`).
2. A freed coefficient stays free only when significant: its chi2 against zero under its a-posteriori
   covariance exceeds the SIGNIFICANCE_LEVEL quantile (p1 and p2 are tested as a pair, 2 degrees of freedom, k3
   alone); the others are held at the file's value again and the joint solve is repeated without them.
3. When no freed coefficient is significant and the joint solve moves the intrinsics only within their
   calibration standard deviations (chi2 of the change below the SIGNIFICANCE_LEVEL quantile), the two sets of
   views agree, and the joint solution is taken: it weighs the evidence of both (the fixed one ignores what the
   hand-eye views say about the lens, e.g. a focal length a fraction of a pixel off, 0.1 mm of depth at 0.45 m).
4. Otherwise the views disagree or add a term, and the joint and fixed solutions predict views they did not see
   before one is taken: the views are split into FOLDS interleaved
   folds, each fold is predicted from solves on the other views (noise fixed at the full solve's) through its
   measured robot poses, its corners reprojected with that solve's intrinsics. The joint solution is taken unless
   its held-out RMS (px) exceeds the fixed one's times HELD_OUT_TOLERANCE. This is a guard, not the evidence: a
   principal point shift and a turn of T_ee_cam move the predicted corners almost alike, so the held-out
   reprojection through the chain barely tells them apart; the significance tests do.
Forced (`--refine-intrinsics`) runs steps 1 and 2 and takes the joint solution; `--no-refine-intrinsics` runs
the fixed solve alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from calib import __version__
from calib.camera_file import CAMERA_FILE_FORMAT_VERSION, camera_info_mapping
from calib.files import load_mapping, utc_now_iso
from calib.handeye.refine import INTRINSICS_NAMES, held_parameters, refine_chain
from calib.handeye.robust import chain_residuals_px

SIGNIFICANCE_LEVEL = 0.99
TESTED_TOGETHER = (("p1", "p2"),)  # the tangential pair describes one decentring: tested as one
FOLDS = 4
HELD_OUT_TOLERANCE = 1.02


@dataclass(frozen=True)
class IntrinsicsDecision:
    """What was done with the intrinsics and why. `freed`: held coefficients freed and kept (significant);
    `not_significant`: freed ones held again, name -> (value, sigma); `held_out_rms_px`: the fixed and joint
    solutions' held-out reprojection RMS (px), when compared."""

    refined: bool
    reason: str
    freed: tuple = ()
    not_significant: dict = field(default_factory=dict)
    held_out_rms_px: dict = field(default_factory=dict)

    def sentence(self) -> str:
        """One line for the console."""
        done = "refined with the chain" if self.refined else "held fixed"
        return f"intrinsics: {done} ({self.reason})"

    def as_record(self) -> dict:
        """The block of handeye.yaml."""
        return {"refined": self.refined, "reason": self.reason, "freed_coefficients": list(self.freed),
                "not_significant": {k: {"value": round(v, 8), "sigma": round(s, 8)}
                                    for k, (v, s) in self.not_significant.items()},
                "held_out_rms_px": {k: round(v, 5) for k, v in self.held_out_rms_px.items()}}


def held_coefficients(camera) -> tuple:
    """The distortion coefficients of `camera`'s model that its calibration held (standard deviation 0), when the
    camera file carries the calibration views' information on them (else none can be freed)."""
    if camera.information is None:
        return ()
    names = INTRINSICS_NAMES[4:4 + len(camera.dist_coeffs)]
    return tuple(n for n in names if n in camera.std_devs and float(camera.std_devs[n]) == 0.0)


def _intrinsics_vector(K, dist) -> np.ndarray:
    """[fx, fy, cx, cy, k1, ...] (px, dimensionless) of a camera matrix and its distortion coefficients."""
    return np.concatenate([[K[0, 0], K[1, 1], K[0, 2], K[1, 2]], dist])


def _significance(refinement, freed) -> tuple[tuple, dict]:
    """(significant freed names, {name: (value, sigma)} of the others) from the joint solve's covariance: each
    group of TESTED_TOGETHER (else each coefficient alone) is significant when its chi2 against zero exceeds the
    SIGNIFICANCE_LEVEL quantile for its size."""
    vector = _intrinsics_vector(refinement.camera_matrix, refinement.dist_coeffs)
    covariance = refinement.covariance_intrinsics
    groups = [tuple(n for n in group if n in freed) for group in TESTED_TOGETHER]
    groups = [g for g in groups if g] + [(n,) for n in freed if not any(n in group for group in TESTED_TOGETHER)]
    kept, dropped = [], {}
    for group in groups:
        index = [INTRINSICS_NAMES.index(n) for n in group]
        value = vector[index]
        statistic = float(value @ np.linalg.solve(covariance[np.ix_(index, index)], value))
        if statistic >= chi2.ppf(SIGNIFICANCE_LEVEL, len(group)):
            kept += group
        else:
            dropped.update({n: (float(vector[i]), float(np.sqrt(covariance[i, i]))) for n, i in zip(group, index)})
    return tuple(kept), dropped


def _joint(views, A_list, X0, Y0, camera, options):
    """The joint solve with every held coefficient freed, then without the insignificant ones."""
    candidates = held_coefficients(camera)
    joint_options = replace(options, refine_intrinsics=True, freed_intrinsics=candidates)
    joint = refine_chain(views, A_list, X0, Y0, camera, joint_options, camera.std_devs)
    kept, dropped = _significance(joint, candidates)
    if dropped:
        joint_options = replace(joint_options, freed_intrinsics=kept)
        joint = refine_chain(views, A_list, joint.X, joint.Y, camera, joint_options, camera.std_devs)
    return joint, joint_options, kept, dropped


def fixed_noise(options, noise):
    """`options` with every sigma fixed at the value the full solve used (for refits on subsets)."""
    sigmas = noise["sigmas"]
    return replace(options, pixel_sigma_px=sigmas["pixel"], robot_sigma_m=sigmas.get("robot_translation"),
                   robot_sigma_rad=sigmas.get("robot_rotation"))


def held_out_rms_px(views, A_list, camera, options, result) -> float:
    """RMS (px) of each fold's corners predicted through the measured robot poses from a solve on the other folds
    (module docstring, step 4); `result` is the solve on all views, its noise and pose the start."""
    fixed = fixed_noise(options, result.noise)
    squared = []
    for fold in range(FOLDS):
        test = list(range(fold, len(views), FOLDS))
        train = [i for i in range(len(views)) if i not in test]
        solve = refine_chain([views[i] for i in train], [A_list[i] for i in train], result.X, result.Y, camera,
                             fixed, camera.std_devs)
        model = replace(camera, camera_matrix=solve.camera_matrix, dist_coeffs=solve.dist_coeffs)
        squared += list(chain_residuals_px([A_list[i] for i in test], solve.X, solve.Y, [views[i] for i in test],
                                           model) ** 2)
    return float(np.sqrt(np.mean(squared)))


def solve_deciding_intrinsics(views, A_list, X0, Y0, camera, options):
    """The refinement with the intrinsics held, refined, or decided by the data (`options.refine_intrinsics` False,
    True, None); returns (refinement, the options it used, IntrinsicsDecision)."""
    fixed_options = replace(options, refine_intrinsics=False, freed_intrinsics=())
    if options.refine_intrinsics is False or not camera.std_devs:
        why = ("the camera file has no standard deviations to weigh them by" if not camera.std_devs
               else "--no-refine-intrinsics")
        return (refine_chain(views, A_list, X0, Y0, camera, fixed_options, camera.std_devs), fixed_options,
                IntrinsicsDecision(False, why))
    joint, joint_options, kept, dropped = _joint(views, A_list, X0, Y0, camera, options)
    freed_text = _freed_text(kept, dropped)
    if options.refine_intrinsics:
        return joint, joint_options, IntrinsicsDecision(True, "--refine-intrinsics" + freed_text, kept, dropped)
    statistic, threshold = _shift_significance(joint, camera, kept)
    moved = f"the intrinsics moved by chi2 {statistic:.1f} against their calibration sigmas, {threshold:.1f} at " \
            f"{SIGNIFICANCE_LEVEL:.0%}"
    if not kept and statistic < threshold:  # both sets of views agree: the joint solve combines their evidence
        return joint, joint_options, IntrinsicsDecision(
            True, "the hand-eye views agree with the intrinsics views (" + moved + ")" + freed_text, (), dropped)
    fixed = refine_chain(views, A_list, X0, Y0, camera, fixed_options, camera.std_devs)
    scores = {"fixed": held_out_rms_px(views, A_list, camera, fixed_options, fixed),
              "joint": held_out_rms_px(views, A_list, camera, joint_options, joint)}
    compared = f"held-out views {scores['joint']:.3f} px joint vs {scores['fixed']:.3f} px fixed"
    evidence = freed_text[2:] if kept else moved
    if scores["joint"] <= HELD_OUT_TOLERANCE * scores["fixed"]:
        return joint, joint_options, IntrinsicsDecision(True, f"{evidence}; {compared}", kept, dropped, scores)
    return fixed, fixed_options, IntrinsicsDecision(
        False, f"{evidence}, but the joint solve predicts held-out views worse: {compared}", (), dropped, scores)


def _shift_significance(joint, camera, freed) -> tuple[float, float]:
    """(chi2 of the joint solve's change of the intrinsics against their calibration standard deviations, its
    SIGNIFICANCE_LEVEL quantile), over the parameters the calibration estimated."""
    names = INTRINSICS_NAMES[:4 + len(camera.dist_coeffs)]
    start = _intrinsics_vector(camera.camera_matrix, camera.dist_coeffs)
    sigmas = np.array([float(camera.std_devs.get(n, 0.0)) for n in names])
    used = (sigmas > 0) & np.array([n not in freed for n in names])
    shift = (_intrinsics_vector(joint.camera_matrix, joint.dist_coeffs) - start)[used] / sigmas[used]
    return float(shift @ shift), float(chi2.ppf(SIGNIFICANCE_LEVEL, max(int(used.sum()), 1)))


def _freed_text(kept, dropped) -> str:
    parts = []
    if kept:
        parts.append(f"freed {', '.join(kept)}")
    if dropped:
        parts.append(f"{', '.join(dropped)} held (not significant at {SIGNIFICANCE_LEVEL:.0%})")
    return "; " + "; ".join(parts) if parts else ""


def refined_camera_path(handeye_path, camera_path) -> Path:
    """Where the refined camera model goes: beside handeye.yaml, named after the original (camera.refined.yaml)."""
    return Path(handeye_path).with_name(Path(camera_path).stem + ".refined.yaml")


def refined_camera_mapping(run) -> dict:
    """A camera file (ROS keys, then our `calibration` block) of the intrinsics refined with the chain: posterior
    standard deviations (0 for a coefficient held), the reason, and the original file's name and hash."""
    refinement, camera, decision = run.refinement, run.camera, run.intrinsics_decision
    original = load_mapping(camera.source_path, "camera file")
    data = camera_info_mapping(refinement.camera_matrix, refinement.dist_coeffs, camera.image_size_px,
                               camera.distortion_model, original.get("camera_name", "camera"))
    names = INTRINSICS_NAMES[:4 + len(refinement.dist_coeffs)]
    posterior = np.sqrt(np.diag(refinement.covariance_intrinsics))
    held = held_parameters(camera.std_devs, len(names), run.options.freed_intrinsics)
    rms = float(np.sqrt(np.mean(np.square(refinement.per_view_corrected_rms_px))))
    data["calibration"] = {
        "format_version": CAMERA_FILE_FORMAT_VERSION,
        "created_at": utc_now_iso(),
        "software_version": __version__,
        "method": "calib handeye: intrinsics refined jointly with T_ee_cam, the board pose and per-view robot "
                  "corrections (gtsam reprojection of every corner)",
        "reason": decision.reason,
        "freed_coefficients": list(decision.freed),
        "rms_px": rms,
        "std_devs": {n: 0.0 if h else float(s) for n, s, h in zip(names, posterior, held)},
        "refined_from": {"file": Path(camera.source_path).name, "sha256": camera.source_sha256},
        "inputs_sha256": run.inputs,
    }
    return data
