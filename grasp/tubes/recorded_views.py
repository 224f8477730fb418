"""Recorded views: colour and depth captures with the arm's pose at each, kept in a folder for offline multi-view
tube localisation (`grasp locate-tubes`).

The folder is a superset of what `calib frames export` writes:

    DIR/images/NAME.png   colour as the camera delivered it (a BGR PNG, as OpenCV writes it)
    DIR/depth/NAME.png    depth registered to the colour image: 16-bit, millimetres, 0 = none
    DIR/frames.yaml       robot: ur5                      # the arm model for q_rad (default ur5)
                          frames:
                            - image: NAME.png
                              frame_number: 12
                              timestamp_s: 3.25
                              q_rad: [6 joint angles, rad]               # and/or
                              T_base_ee: 4x4 flange pose in the base frame (m)   # and/or
                              flange_pose: [x, y, z, rx, ry, rz]         # m, rotation vector in rad
    DIR/layout.yaml       optional: the cell layout (grasp.pick.layout), used when none is given

Every frame needs at least one of the three poses. When it has several, they must agree within POSE_AGREEMENT_M
and POSE_AGREEMENT_RAD. The pose used is the stated one: T_base_ee, else flange_pose, else the forward kinematics
of q_rad. The images are as captured: read_views undistorts them with the camera file's lens distortion (a
ClearGrasp intrinsics file has none).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calib.camera_file import read_camera_file
from calib.errors import InputError
from calib.file_names import not_a_file
from calib.files import atomic_write_bytes, atomic_write_text, dump_yaml, load_mapping, utc_now_iso
from calib.frame_sources.export import depth_png_bytes, png_bytes
from calib.handeye.handeye_file import read_handeye_file
from calib.transforms import from_ur_pose, nested_list, orthonormality_error, transform_distance
from grasp.depth.camera import Intrinsics, read_intrinsics
from grasp.depth.checks import check_same_size
from grasp.depth.frames import RgbdFrame
from grasp.depth.images import read_depth, read_rgb
from grasp.kinematics import NOMINAL_MODELS, URKinematics
from grasp.tubes.locate import HoleResult, locate_tubes, view_cues
from grasp.tubes.multiview import View

FRAMES_FILE, IMAGES_FOLDER, DEPTH_FOLDER, LAYOUT_FILE = "frames.yaml", "images", "depth", "layout.yaml"
DEFAULT_ROBOT = "ur5"
POSE_AGREEMENT_M, POSE_AGREEMENT_RAD = 1e-3, 0.01  # how far a frame's poses (q_rad, T_base_ee, flange_pose) may differ
ORTHONORMAL_TOLERANCE = 1e-4  # a stated T_base_ee's rotation may be this far from orthonormal (rounded numbers)


@dataclass(frozen=True)
class RecordedView:
    """One view to record: its name (the stem of its image files), the camera's frame number and timestamp (s),
    colour (H x W x 3 uint8 RGB), depth registered to it (H x W, m; 0 or NaN = none), and the arm's pose at the
    capture: the joint angles q_rad (6, rad) and/or the flange pose T_base_ee (4x4, base frame, m). At least one
    pose is needed."""

    name: str
    frame_number: int
    timestamp_s: float
    rgb: np.ndarray
    depth_m: np.ndarray
    q_rad: np.ndarray | None = None
    T_base_ee: np.ndarray | None = None


def write_views(out_dir, views: list[RecordedView], robot: str = DEFAULT_ROBOT) -> Path:
    """Write views into out_dir in the folder format of the module docstring (robot: the arm model of the q_rad,
    a name of grasp.kinematics.NOMINAL_MODELS). Every file is written atomically, frames.yaml last; returns its
    path."""
    unposed = [view.name for view in views if view.q_rad is None and view.T_base_ee is None]
    if unposed:
        raise ValueError(f"views {', '.join(unposed)}: give q_rad or T_base_ee (a view without a pose cannot be "
                         f"located); nothing written")
    out_dir = Path(out_dir)
    entries = []
    for view in views:
        image = f"{view.name}.png"
        atomic_write_bytes(out_dir / IMAGES_FOLDER / image, png_bytes(cv2.cvtColor(view.rgb, cv2.COLOR_RGB2BGR)))
        atomic_write_bytes(out_dir / DEPTH_FOLDER / image, depth_png_bytes(view.depth_m))
        entry = {"image": image, "frame_number": int(view.frame_number), "timestamp_s": float(view.timestamp_s)}
        if view.q_rad is not None:
            entry["q_rad"] = [float(v) for v in view.q_rad]
        if view.T_base_ee is not None:
            entry["T_base_ee"] = nested_list(view.T_base_ee)
        entries.append(entry)
    frames_path = out_dir / FRAMES_FILE
    atomic_write_text(frames_path, dump_yaml({"recorded": utc_now_iso(), "robot": robot, "frames": entries}))
    return frames_path


def _numbers(entry: dict, key: str, shape: tuple, label: str, path) -> np.ndarray:
    """entry[key] as finite float64 numbers of the given shape; InputError naming the frame and the key."""
    try:
        values = np.asarray(entry[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{label}: {key} holds malformed numbers", path) from None
    if values.shape != shape:
        raise InputError(f"{label}: {key} must be {' x '.join(map(str, shape))} numbers, got shape {values.shape}",
                         path)
    if not np.all(np.isfinite(values)):
        raise InputError(f"{label}: {key} holds non-finite numbers", path)
    return values


def _frame_pose(entry: dict, kinematics: URKinematics, label: str, path) -> np.ndarray:
    """T_base_ee (4x4, m) of one frames.yaml entry from its T_base_ee, flange_pose and/or q_rad, checked to agree."""
    poses = []
    if "T_base_ee" in entry:
        T = _numbers(entry, "T_base_ee", (4, 4), label, path)
        if not np.allclose(T[3], [0, 0, 0, 1]) or orthonormality_error(T[:3, :3]) > ORTHONORMAL_TOLERANCE:
            raise InputError(f"{label}: T_base_ee is not a rigid transform", path)
        poses.append(("T_base_ee", T))
    if "flange_pose" in entry:
        poses.append(("flange_pose", from_ur_pose(_numbers(entry, "flange_pose", (6,), label, path))))
    if "q_rad" in entry:
        poses.append(("q_rad", kinematics.forward(_numbers(entry, "q_rad", (6,), label, path))))
    if not poses:
        raise InputError(f"{label}: no pose (give q_rad, T_base_ee or flange_pose)", path)
    (used, T_base_ee), others = poses[0], poses[1:]
    for name, T in others:
        distance_m, angle_rad = transform_distance(T_base_ee, T)
        if distance_m > POSE_AGREEMENT_M or angle_rad > POSE_AGREEMENT_RAD:
            raise InputError(f"{label}: {name} and {used} disagree by {1000 * distance_m:.1f} mm / {angle_rad:.4f} "
                             f"rad (at most {1000 * POSE_AGREEMENT_M:.0f} mm / {POSE_AGREEMENT_RAD} rad)", path)
    return T_base_ee


def read_camera(path) -> tuple[Intrinsics, np.ndarray]:
    """The intrinsics (px) of the recorded images' camera and its lens distortion (OpenCV order; zeros for a
    ClearGrasp intrinsics file, which has none)."""
    intrinsics = read_intrinsics(path)
    if "camera_matrix" in load_mapping(path, "intrinsics file"):
        return intrinsics, np.asarray(read_camera_file(path).dist_coeffs, dtype=np.float64)
    return intrinsics, np.zeros(5)


def undistorted(rgb: np.ndarray, depth_m: np.ndarray, intrinsics: Intrinsics, distortion) -> tuple:
    """Colour and depth (m) of a distorted capture resampled onto the undistorted pinhole image of the same camera
    matrix (colour bilinear, depth nearest; pixels from outside the capture are black and 0 = no depth)."""
    if not np.any(distortion):
        return rgb, depth_m
    K = intrinsics.matrix()
    size = (intrinsics.width_px, intrinsics.height_px)
    map_u, map_v = cv2.initUndistortRectifyMap(K, np.asarray(distortion), None, K, size, cv2.CV_32FC1)
    return (cv2.remap(rgb, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT),
            cv2.remap(depth_m, map_u, map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT))


def read_views(frames_dir, intrinsics_path, handeye_path) -> list[tuple[View, RgbdFrame]]:
    """Every recorded view of frames_dir (the folder format of the module docstring) as a View through the
    eye-in-hand calibration of handeye_path (View.calibrated: its T_ee_cam and largest per-axis 1-sigmas, a UR5's
    repeatability) with its undistorted RgbdFrame (also View.frame).
    InputError naming the file on any bad input."""
    frames_dir = Path(frames_dir)
    frames_path = frames_dir / FRAMES_FILE
    data = load_mapping(frames_path, "frames file")
    entries = data.get("frames")
    if not isinstance(entries, list) or not entries:
        raise InputError("no frames listed (expected `frames:` a list of {image, frame_number, timestamp_s, pose})",
                         frames_path)
    robot = data.get("robot", DEFAULT_ROBOT)
    if not isinstance(robot, str) or robot not in NOMINAL_MODELS:
        raise InputError(f"robot must be one of {', '.join(NOMINAL_MODELS)}, got {robot!r}", frames_path)
    kinematics = URKinematics(NOMINAL_MODELS[robot])  # no TCP offset: forward() is the flange pose
    intrinsics, distortion = read_camera(intrinsics_path)
    handeye = read_handeye_file(handeye_path)
    chain_camera = handeye.camera_file(intrinsics_path)
    if chain_camera != Path(intrinsics_path):  # the model refined with the chain
        intrinsics, distortion = read_camera(chain_camera)
    if handeye.setup != "eye-in-hand":
        raise InputError(f"recorded views need an eye-in-hand calibration, this one is {handeye.setup}",
                         handeye_path)
    pairs, seen = [], set()
    for number, entry in enumerate(entries, 1):
        image = entry.get("image") if isinstance(entry, dict) else None
        if not isinstance(image, str) or not image:
            raise InputError(f"frame {number}: needs `image`, the file name in {IMAGES_FOLDER}/", frames_path)
        if image in seen:
            raise InputError(f"frame {number}: image {image} is listed twice", frames_path)
        seen.add(image)
        T_base_ee = _frame_pose(entry, kinematics, f"frame {number} ({image})", frames_path)
        rgb_path, depth_path = frames_dir / IMAGES_FOLDER / image, frames_dir / DEPTH_FOLDER / image
        rgb, depth = read_rgb(rgb_path), read_depth(depth_path)
        check_same_size(rgb, depth, rgb_path, depth_path)
        intrinsics.check_image(rgb.shape, rgb_path)
        rgb, depth = undistorted(rgb, depth, intrinsics, distortion)
        name = Path(image).stem
        frame = RgbdFrame(name, rgb, depth, intrinsics)
        view = View.calibrated(name, intrinsics, T_base_ee, handeye.X, handeye.sigma_translation_m,
                               handeye.sigma_rotation_rad, frame)
        pairs.append((view, frame))
    return pairs


@dataclass(frozen=True)
class LocatedTubes:
    """What `grasp locate-tubes` found: the completion method whose cues were used, the views' names and every
    hole of the source rack (grasp.tubes.locate.HoleResult)."""

    method: str
    views: list
    holes: list[HoleResult]

    def as_dict(self) -> dict:
        """JSON-ready: method, views and every hole (HoleResult.as_dict: top in m, sigmas in m, tilt in rad)."""
        return {"method": self.method, "views": list(self.views), "holes": [h.as_dict() for h in self.holes]}


def locate_in_recorded_views(frames_dir, intrinsics_path, handeye_path, layout_path=None,
                             method_name: str | None = None) -> LocatedTubes:
    """Every hole of the layout's source rack from the recorded views of frames_dir: each view's cues by the
    completion method (learned or geometric; None: auto, see grasp.pick.perception.completion_method), then
    grasp.tubes.locate.locate_tubes.
    layout_path None: DIR/layout.yaml. Every input is read and checked before the first view is completed."""
    from grasp.pick.layout import read_layout  # grasp.pick loads the executor (seconds): only when locating
    from grasp.pick.perception import completion_method

    if layout_path is None:
        layout_path = Path(frames_dir) / LAYOUT_FILE
        if not_a_file(layout_path) == "not found":
            raise InputError("no cell layout: give --layout LAYOUT.yaml or put layout.yaml beside frames.yaml",
                             layout_path)
    layout = read_layout(layout_path)
    pairs = read_views(frames_dir, intrinsics_path, handeye_path)
    method = completion_method(method_name or "auto")
    cues = [view_cues(method, view, frame) for view, frame in pairs]
    return LocatedTubes(method.name, [view.name for view, _ in pairs], locate_tubes(cues, layout.source))
