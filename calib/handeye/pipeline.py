"""`calib handeye` as a library call: robot poses and board views in, the verified chain and its evidence out."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib.camera_file import read_camera_file
from calib.errors import InputError
from calib.files import sha256_file
from calib.handeye import robust
from calib.handeye.board_poses import (
    choose_consistent_orders, estimate_board_pose, half_turn_transform, turn_view,
)
from calib.handeye.chain import CHAIN_NAMES, robot_side
from calib.handeye.closed_form import board_from_x, compare_methods
from calib.handeye.inputs import board_views_for_camera, pair_by_name
from calib.handeye.motion_quality import assess_motion
from calib.handeye.pose_file import read_camera_poses, read_robot_poses
from calib.handeye.refine import RefinementOptions, refine_chain
from calib.handeye.refine_poses import refine_chain_from_poses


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


def _exclude(indices, reason_of, active, excluded):
    for i in sorted(indices, reverse=True):
        excluded.append({"image": active[i], "reason": reason_of(i)})
    keep = [i for i in range(len(active)) if i not in set(indices)]
    return keep


def calibrate_handeye(poses_path, camera_path, board=None, images=None, camera_poses_path=None,
                      setup="eye-in-hand", options=RefinementOptions(), detector="classic") -> HandEyeRun:
    """Solve the hand-eye chain (see `calib.handeye.chain`) from a pose file and board images or board poses."""
    if (images is None) == (camera_poses_path is None):
        raise InputError("give exactly one of --images DIR or --camera-poses FILE")
    if images is not None and camera_path is None:
        raise InputError("--images needs --intrinsics camera.yaml")
    camera = read_camera_file(camera_path) if camera_path is not None else None
    robot = read_robot_poses(poses_path)
    inputs = {"poses": sha256_file(poses_path), "intrinsics": camera.source_sha256 if camera else None}
    robot_side(np.eye(4), setup)  # rejects an unknown set-up before any work
    names = CHAIN_NAMES[setup]
    excluded, not_found, turned = [], [], []
    if images is not None:
        paths, views, not_found = board_views_for_camera(images, board, camera, detector, camera_path)
        pair_by_name(robot, [p.name for p in paths], poses_path, "images")
        inputs["images"] = {v.name: v.source_sha256 for v in views}
        poses = [estimate_board_pose(v, camera) for v in views]
        active = [v.name for v in views]
        A = [robot_side(robot[n], setup) for n in active]
        C = [p.T_cam_board for p in poses]
        turn = half_turn_transform(board.pattern_size, board.square_size_m)
        flags, refused = choose_consistent_orders(A, C, turn) if len(A) >= 2 else (np.zeros(len(A), bool), [])
        for i, flag in enumerate(flags):
            if flag:
                views[i], C[i] = turn_view(views[i]), C[i] @ turn
                turned.append(active[i])
        rms = [p.rms_px for p in poses]
        keep = _exclude(refused, lambda i: "board corner order agrees with the robot motion in neither or both "
                        "half-turns (wrong image/pose pairing?)", active, excluded)
        blurred = robust.pnp_outliers([rms[i] for i in keep])
        keep = [keep[k] for k in _exclude(blurred, lambda k: f"board pose fits poorly: PnP RMS {rms[keep[k]]:.2f} px "
                                          f"(blurred or glare?)", [active[i] for i in keep], excluded)]
    else:
        measured = read_camera_poses(camera_poses_path)
        pair_by_name(robot, list(measured), poses_path, "camera poses")
        inputs["camera_poses"] = sha256_file(camera_poses_path)
        active = sorted(measured)
        views = None
        A = [robot_side(robot[n], setup) for n in active]
        C = [measured[n] for n in active]
        keep = list(range(len(active)))
    if len(keep) < 3:
        raise InputError(f"only {len(keep)} usable view(s); hand-eye needs at least 3")
    sub = lambda items: [items[i] for i in keep]  # noqa: E731
    chain_out = robust.find_chain_outliers(sub(A), sub(C), sub(views) if views else None, camera if views else None)
    keep = [keep[k] for k in _exclude(
        chain_out, lambda k: "disagrees with the other views through the chain (wrong image/pose pairing, "
        "or the board or camera moved)", sub(active), excluded)]
    A_used, C_used = sub(A), sub(C)
    warnings = assess_motion(A_used)
    methods = compare_methods(A_used, C_used)
    X0 = methods["TSAI"]["X"]
    Y0 = board_from_x(A_used, X0, C_used)
    if views is not None:
        refinement = refine_chain(sub(views), A_used, X0, Y0, camera, options, camera.std_devs)
        per_view = dict(zip(sub(active), refinement.per_view_rms_px))
    else:
        refinement = refine_chain_from_poses(A_used, C_used, X0, Y0)
        per_view = {}
    return HandEyeRun(
        setup, names, refinement.X, refinement.Y, refinement.sigma_translation_m, refinement.sigma_rotation_rad,
        methods, sub(active), dict(zip(sub(active), sub([robot[n] for n in active]))), dict(zip(sub(active), C_used)),
        per_view, excluded, not_found, turned, warnings, board, camera, inputs, refinement,
        options.pixel_sigma_px or (camera.rms_px if camera else None), options,
    )
