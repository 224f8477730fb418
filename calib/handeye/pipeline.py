"""`calib handeye` as a library call: robot poses and board views in, the verified chain and its evidence out."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib.camera_file import read_camera_file
from calib.errors import CheckFailed, InputError
from calib.files import sha256_file
from calib.handeye import robust
from calib.handeye.board_poses import (
    choose_consistent_orders, estimate_board_pose, half_turn_transform, turn_view,
)
from calib.handeye.chain import CHAIN_NAMES, require_setup, robot_side
from calib.handeye.closed_form import board_from_x, compare_methods
from calib.handeye.conventions import check_conventions, check_intrinsics
from calib.handeye.inputs import board_views_for_camera, pair_by_name
from calib.handeye.joint_intrinsics import fixed_noise, solve_deciding_intrinsics
from calib.handeye.leave_one_out import leave_one_out, refinement_predicts_worse
from calib.handeye.motion_quality import assess_motion, refuse_unmoved_robot
from calib.handeye.pose_file import read_camera_poses, read_robot_poses
from calib.handeye.refine import RefinementOptions, refine_chain
from calib.handeye.refine_poses import refine_chain_from_poses
from calib.handeye.tag_poses import resolve_tag_poses
from calib.single_tag import SingleTag


@dataclass
class HandEyeRun:
    """The solve and its evidence. X and Y are named by `names` (T_ee_cam / T_base_board for eye-in-hand)."""

    setup: str
    names: object
    X: np.ndarray
    Y: np.ndarray
    sigma_translation_m: np.ndarray
    sigma_rotation_rad: np.ndarray
    methods: dict
    used: list[str]
    robot_poses: dict
    camera_poses: dict
    per_view_rms_px: dict
    excluded: list[dict] = field(default_factory=list)
    not_found: list[str] = field(default_factory=list)
    turned: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    board: object = None
    camera: object = None
    inputs: dict = field(default_factory=dict)
    refinement: object = None
    pixel_sigma_px: float | None = None
    options: RefinementOptions = RefinementOptions()
    pnp_rms_px: dict = field(default_factory=dict)
    per_view_corrected_rms_px: dict = field(default_factory=dict)
    robot_noise: dict | None = None
    leave_one_out: dict = field(default_factory=dict)
    input_checks: list = field(default_factory=list)
    intrinsics_decision: object = None
    flipped: list[str] = field(default_factory=list)  # tag views given IPPE's other solution (tag_poses)


# UR repeatability (UR5 datasheet: +-0.1 mm) and a matching rotation, as RMS of the pose error's magnitude.
REPEATABILITY_MM, REPEATABILITY_DEG = 0.1, 0.01
NOISE_WARNING_FACTOR = 3.0


def _rms_magnitude(sigmas, translation_groups, rotation_groups) -> dict:
    """RMS magnitude (mm, deg) of an error whose per-axis sigmas are those of the groups named (m, rad)."""
    return {"translation_rms_mm": float(np.sqrt(sum(sigmas[g] ** 2 for g in translation_groups)) * 1000),
            "rotation_rms_deg": float(np.degrees(np.sqrt(sum(sigmas[g] ** 2 for g in rotation_groups))))}


def robot_noise_summary(noise) -> dict | None:
    """The robot-pose error as RMS magnitude (mm, deg) and which of its sigmas were estimated.

    With corners it is the robot's own error (sqrt(3) x the per-axis sigma). With board poses alone it is the
    robot's and the detector's together: the RMS discrepancy through the chain at the board, and per source
    (`sources`: what turns the camera, measured at the camera, and the detector's error about the board; see
    `calib.handeye.refine_poses`). None without robot-pose corrections.
    """
    sigmas, estimated = noise["sigmas"], noise["estimated"]
    if "robot_translation" in noise["chi2"]:
        names = ["robot_translation", "robot_rotation"]
        return {**_rms_magnitude(sigmas, [names[0]] * 3, [names[1]] * 3),
                "estimated": [g for g in names if g in estimated], "includes_detector_error": False}
    if "chain_rms_at_board" not in noise:
        return None
    chain = noise["chain_rms_at_board"]
    sources = {}
    for side in ("camera", "board"):
        groups = {kind: [g for g in sigmas if g.startswith(f"{side}_{kind}_")] for kind in ("translation", "rotation")}
        magnitude = _rms_magnitude(sigmas, groups["translation"], groups["rotation"])
        sources[side] = {k: round(v, 5) for k, v in magnitude.items()}
    return {"translation_rms_mm": chain["translation_mm"], "rotation_rms_deg": chain["rotation_deg"],
            "estimated": [g for g in sigmas if g in estimated], "includes_detector_error": True, "sources": sources}


def pose_error_sources(summary) -> str:
    """The two sources of a pose-only discrepancy as a phrase for the console and warnings."""
    camera, board = summary["sources"]["camera"], summary["sources"]["board"]
    return (f"turning the camera {camera['rotation_rms_deg']:.3f} deg / {camera['translation_rms_mm']:.2f} mm at "
            f"the camera, the detector's {board['rotation_rms_deg']:.3f} deg / {board['translation_rms_mm']:.2f} mm "
            "about the board")


def robot_noise_warning(summary) -> str | None:
    """A warning when the estimated robot-pose error is far above UR repeatability."""
    if summary is None or not summary["estimated"]:
        return None
    mm, deg = summary["translation_rms_mm"], summary["rotation_rms_deg"]
    if mm < NOISE_WARNING_FACTOR * REPEATABILITY_MM and deg < NOISE_WARNING_FACTOR * REPEATABILITY_DEG:
        return None
    if summary["includes_detector_error"]:
        what = (f"robot and board poses disagree through the chain by ~{mm:.2f} mm / {deg:.3f} deg RMS at the board "
                f"({pose_error_sources(summary)})")
    else:
        what = f"robot poses are off by ~{mm:.2f} mm / {deg:.3f} deg RMS"
    return (f"{what}, far more than UR repeatability ({REPEATABILITY_MM} mm / {REPEATABILITY_DEG} deg): check the "
            "TCP, the pose source and time sync")


def _exclude(indices, reason_of, names, excluded) -> list[int]:
    """Record the views at `indices` (into `names`) as excluded with their reasons; return the kept indices."""
    for i in sorted(indices, reverse=True):
        excluded.append({"image": names[i], "reason": reason_of(i)})
    return [i for i in range(len(names)) if i not in set(indices)]


@dataclass
class _Observations:
    """The views entering the solve: names, robot side A_i, board poses C_i, corners (None for pose-only data).

    `detected_C` are the board poses in the detector's corner order (before the half turns), `turn` the board's half
    turn when its corner order is ambiguous (else None)."""

    names: list
    A: list
    C: list
    views: list | None
    keep: list
    excluded: list = field(default_factory=list)
    turned: list = field(default_factory=list)
    not_found: list = field(default_factory=list)
    pnp_rms_px: dict = field(default_factory=dict)
    detected_C: list = field(default_factory=list)
    turn: np.ndarray | None = None
    flipped: list = field(default_factory=list)

    def kept(self, items):
        return [items[i] for i in self.keep]


def _from_images(images, board, camera, camera_path, robot, poses_path, setup, detector, inputs) -> _Observations:
    """Detect, pair, pose and order the image views; exclude the refused and the blurred ones."""
    paths, views, not_found = board_views_for_camera(images, board, camera, detector, camera_path)
    pair_by_name(robot, [p.name for p in paths], poses_path, "images")
    inputs["images"] = {v.name: v.source_sha256 for v in views}
    names = [v.name for v in views]
    A = [robot_side(robot[n], setup) for n in names]
    tag = resolve_tag_poses(views, camera, A) if isinstance(board, SingleTag) else None  # IPPE's two solutions
    poses = tag.poses if tag is not None else [estimate_board_pose(v, camera) for v in views]
    C = [p.T_cam_board for p in poses]
    # id boards (ChArUco, AprilGrid) have one corner order only
    turn = half_turn_transform(board.pattern_size, board.square_size_m) if board.symmetric else None
    obs = _Observations(names, A, C, views, list(range(len(names))), not_found=not_found,
                        pnp_rms_px={n: p.rms_px for n, p in zip(names, poses)}, detected_C=list(C), turn=turn)
    flags, refused = np.zeros(len(A), bool), []
    if turn is not None and len(A) >= 2:
        flags, refused = choose_consistent_orders(A, C, turn)
    for i, flag in enumerate(flags):
        if flag:
            views[i], C[i] = turn_view(views[i]), C[i] @ turn
            obs.turned.append(names[i])
    tag_refused = tag.refused if tag is not None else {}
    obs.flipped = [names[i] for i in tag.flipped] if tag is not None else []
    obs.keep = _exclude([*refused, *tag_refused], lambda i: tag_refused.get(i, "board corner order agrees with the "
                        "robot motion in neither or both half-turns (wrong image/pose pairing?)"), names, obs.excluded)
    rms = obs.kept([p.rms_px for p in poses])
    blurred = robust.pnp_outliers(rms)
    kept_positions = _exclude(blurred, lambda k: f"board pose fits poorly: PnP RMS {rms[k]:.2f} px (blurred or "
                              "glare?)", obs.kept(names), obs.excluded)
    obs.keep = [obs.keep[k] for k in kept_positions]
    return obs


def _from_camera_poses(camera_poses_path, robot, poses_path, setup, inputs) -> _Observations:
    """Pair board poses measured by another detector with the robot poses."""
    measured = read_camera_poses(camera_poses_path)
    pair_by_name(robot, list(measured), poses_path, "camera poses")
    inputs["camera_poses"] = sha256_file(camera_poses_path)
    names = sorted(measured)
    return _Observations(names, [robot_side(robot[n], setup) for n in names], [measured[n] for n in names], None,
                         list(range(len(names))))


def _initial_method(methods):
    for name in ("TSAI", "PARK", "HORAUD", "DANIILIDIS", "ANDREFF"):
        if methods.get(name) is not None:
            return methods[name]["X"]
    raise InputError("every closed-form hand-eye method failed on these views: the motion is degenerate")


def _refine(obs, A_used, C_used, X0, Y0, camera, options, warnings):
    """The refinement on the kept views, the options it used, a function refitting it on a subset (same noise) for
    leave-one-out, and the intrinsics decision (`calib.handeye.joint_intrinsics`; None without corners)."""
    if obs.views is None:
        refinement = refine_chain_from_poses(A_used, C_used, X0, Y0)

        def refit(indices):
            result = refine_chain_from_poses([A_used[i] for i in indices], [C_used[i] for i in indices],
                                             refinement.X, refinement.Y, refinement.noise["sigmas"])
            return result.X, result.Y
        return refinement, options, refit, None
    if options.refine_intrinsics and not camera.std_devs:
        warnings.append("--refine-intrinsics needs the intrinsics' standard deviations (calibration.std_devs in "
                        "a camera file from calib intrinsics); this camera file has none, so the intrinsics were "
                        "held fixed")
    views = obs.kept(obs.views)
    refinement, options, decision = solve_deciding_intrinsics(views, A_used, X0, Y0, camera, options)
    fixed = fixed_noise(options, refinement.noise)

    def refit(indices):
        result = refine_chain([views[i] for i in indices], [A_used[i] for i in indices], refinement.X, refinement.Y,
                              camera, fixed, camera.std_devs)
        return result.X, result.Y
    return refinement, options, refit, decision


def _solved_camera(obs, camera, C_used, refinement, decision):
    """The camera model the result comes with and the board poses through it: the refined intrinsics (board poses
    re-estimated by PnP) when they were refined with the chain, else the file's and the poses as measured."""
    if decision is None or not decision.refined:
        return camera, C_used
    solved = replace(camera, camera_matrix=refinement.camera_matrix, dist_coeffs=refinement.dist_coeffs)
    return solved, [estimate_board_pose(view, solved).T_cam_board for view in obs.kept(obs.views)]


def _check_inputs(obs, poses_path, camera_poses_path, setup, camera, camera_path, force, warnings) -> list:
    """The verdicts of `calib.handeye.conventions` on all observed views. A failed one raises CheckFailed naming
    it, or with `force` becomes a warning."""
    verdicts = []
    if obs.views is not None:
        verdicts.append(check_intrinsics(obs.views, camera, list(obs.pnp_rms_px.values()), camera_path))
    verdicts.append(check_conventions(obs.names, poses_path, setup, obs.detected_C if obs.views is not None else None,
                                      obs.turn, camera_poses_path))
    failed = [verdict.message for verdict in verdicts if not verdict.passed]
    if failed and not force:
        raise CheckFailed("; ".join(failed) + "; nothing written (--force writes the result anyway)")
    warnings.extend(f"{message} (written anyway: --force)" for message in failed)
    return verdicts


def calibrate_handeye(poses_path, camera_path, board=None, images=None, camera_poses_path=None,
                      setup="eye-in-hand", options=RefinementOptions(), detector="classic",
                      with_leave_one_out=True, force=False) -> HandEyeRun:
    """Solve the hand-eye chain (see `calib.handeye.chain`) from a pose file and board images or board poses.

    The inputs are checked first (`calib.handeye.conventions`): intrinsics that do not fit the images, or poses
    that fit another reading far better than the given one, raise CheckFailed before the solve, unless `force`
    (then the solve goes on with a warning). With `with_leave_one_out`, every method is also refitted once per view
    without it (see `calib.handeye.leave_one_out`); that costs one refinement per view.
    """
    if (images is None) == (camera_poses_path is None):
        raise InputError("give exactly one of --images DIR or --camera-poses FILE")
    if images is not None and camera_path is None:
        raise InputError("--images needs --intrinsics camera.yaml")
    require_setup(setup)
    camera = read_camera_file(camera_path) if camera_path is not None else None
    robot = read_robot_poses(poses_path)
    refuse_unmoved_robot(robot, poses_path)
    inputs = {"poses": sha256_file(poses_path), "intrinsics": camera.source_sha256 if camera else None}
    if images is not None:
        obs = _from_images(images, board, camera, camera_path, robot, poses_path, setup, detector, inputs)
    else:
        obs = _from_camera_poses(camera_poses_path, robot, poses_path, setup, inputs)
    if len(obs.keep) < 3:
        raise InputError(f"only {len(obs.keep)} usable view(s); hand-eye needs at least 3")
    input_warnings = []
    input_checks = _check_inputs(obs, poses_path, camera_poses_path, setup, camera, camera_path, force,
                                 input_warnings)
    with_corners = obs.views is not None
    chain_out = robust.find_chain_outliers(obs.kept(obs.A), obs.kept(obs.C),
                                           obs.kept(obs.views) if with_corners else None,
                                           camera if with_corners else None)
    kept_positions = _exclude(chain_out, lambda k: "disagrees with the other views through the chain (wrong "
                              "image/pose pairing, or the board or camera moved)", obs.kept(obs.names), obs.excluded)
    obs.keep = [obs.keep[k] for k in kept_positions]
    names, A_used, C_used = obs.kept(obs.names), obs.kept(obs.A), obs.kept(obs.C)
    warnings = input_warnings + assess_motion(A_used)
    methods = compare_methods(A_used, C_used)
    X0 = _initial_method(methods)
    Y0 = board_from_x(A_used, X0, C_used)
    refinement, options, refit, decision = _refine(obs, A_used, C_used, X0, Y0, camera, options, warnings)
    per_view = dict(zip(names, refinement.per_view_rms_px))
    noise = robot_noise_summary(refinement.noise)
    if robot_noise_warning(noise):
        warnings.append(robot_noise_warning(noise))
    table = {}
    if with_leave_one_out:
        held_out_camera, held_out_C = _solved_camera(obs, camera, C_used, refinement, decision)
        table = leave_one_out(A_used, held_out_C, obs.kept(obs.views) if with_corners else None, held_out_camera,
                              refit)
        warning = refinement_predicts_worse(table)
        if warning:
            warnings.append(warning)
    return HandEyeRun(
        setup, CHAIN_NAMES[setup], refinement.X, refinement.Y, refinement.sigma_translation_m,
        refinement.sigma_rotation_rad, methods, names, {n: robot[n] for n in names}, dict(zip(names, C_used)),
        per_view, obs.excluded, obs.not_found, obs.turned, warnings, board, camera, inputs, refinement,
        refinement.noise["sigmas"].get("pixel"), options, obs.pnp_rms_px,
        dict(zip(names, refinement.per_view_corrected_rms_px)), noise, table, input_checks, decision,
        flipped=[n for n in obs.flipped if n in names],
    )
