"""Reading named pose lists: the robot's flange poses (poses.yaml) and board poses from another detector.

poses.yaml: `poses:` is a list; each entry has `image: NAME` and the flange pose in the base frame as one of
- `tcp_pose: [x, y, z, rx, ry, rz]` (UR convention: metres, rotation vector in radians),
- `T_base_ee`: a 4x4 matrix (rows),
- `position: [x, y, z]` with `quaternion: [x, y, z, w]`.

Camera poses (`--camera-poses`): `poses:` entries with `image: NAME` and `T_cam_board` (4x4), or `rvec` + `tvec`
(OpenCV's solvePnP output, radians and metres), or position + quaternion.

Other tools' files (a pose CSV, easy_handeye2 samples, MoveIt Calibration samples, geometry_msgs-style poses) are
read through `calib.handeye.foreign_poses`.

A `PoseConvention` reads the same numbers another way (rvec in degrees, quaternions w first, rotation blocks
transposed, every pose inverted): the mistakes that keep a file well-formed. `calib.handeye.conventions`
solves each reading and names the one the data fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import InputError
from calib.handeye.foreign_poses import pose_entries
from calib.transforms import from_quaternion, from_rvec_tvec, from_ur_pose, invert, orthonormality_error

MAX_PLAUSIBLE_TRANSLATION_M = 3.0
MAX_MILLIMETRE_TRANSLATION = 10_000.0  # above 3 "m" but at most this: millimetres; beyond it no unit makes sense
ORTHONORMAL_TOLERANCE = 1e-4
MAX_ROTATION_VECTOR_RAD = np.pi + 1e-3  # a UR controller's rotation vectors are at most pi long (rounding allowed)


@dataclass(frozen=True)
class PoseConvention:
    """How the numbers of a pose entry are read; the default is the documented reading.

    rotvec_degrees: rvec rotation vectors in degrees (a tcp_pose in degrees is refused as read: longer than pi);
    quaternion_wxyz: quaternion lists as [w, x, y, z] (also named x, y, z, w fields filled from a w-first array);
    transposed: 4x4 matrices with their rotation block transposed; inverted: every pose is the inverse of the
    documented one (T_ee_base for T_base_ee, T_board_cam for T_cam_board).
    """

    rotvec_degrees: bool = False
    quaternion_wxyz: bool = False
    transposed: bool = False
    inverted: bool = False


AS_DOCUMENTED = PoseConvention()
ROTATION_MATRIX_KEYS = ("T_base_ee", "T_cam_board")


def _reinterpreted(entry, convention: PoseConvention):
    """The entry with its numbers rewritten so that the documented parser reads them under `convention` (all but
    the inversion, which applies to the parsed pose). Only called on entries already read as documented."""
    if not (convention.rotvec_degrees or convention.quaternion_wxyz or convention.transposed):
        return entry
    entry = dict(entry)
    if convention.rotvec_degrees and "rvec" in entry:
        entry["rvec"] = np.radians(entry["rvec"]).tolist()
    if convention.quaternion_wxyz and "quaternion" in entry:
        entry["quaternion"] = np.roll(entry["quaternion"], -1).tolist()
    for key in ROTATION_MATRIX_KEYS if convention.transposed else ():
        if key in entry:
            T = np.array(entry[key], dtype=np.float64)
            T[:3, :3] = T[:3, :3].T
            entry[key] = T.tolist()
    return entry


def _vector(value, length, where, key, path) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise InputError(f"{where}: {key} must be a list of {length} numbers", path)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise InputError(f"{where}: {key} holds malformed numbers {value!r}", path)
    array = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise InputError(f"{where}: {key} holds non-finite numbers", path)
    return array


def _matrix4(value, where, key, path) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise InputError(f"{where}: {key} must be a 4x4 matrix (a list of 4 rows)", path)
    T = np.vstack([_vector(row, 4, where, key, path) for row in value])
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-9):
        raise InputError(f"{where}: {key} last row must be [0, 0, 0, 1]", path)
    error = orthonormality_error(T[:3, :3])
    if error > ORTHONORMAL_TOLERANCE:
        raise InputError(f"{where}: {key} rotation is not orthonormal (error {error:.2g})", path)
    return T


def _position_quaternion(entry, where, path) -> np.ndarray:
    if "quaternion" not in entry:
        raise InputError(f"{where}: position needs a quaternion [x, y, z, w]", path)
    quaternion = _vector(entry["quaternion"], 4, where, "quaternion", path)
    if abs(np.linalg.norm(quaternion) - 1.0) > 1e-3:
        raise InputError(f"{where}: quaternion is not of unit length (norm {np.linalg.norm(quaternion):.4f})", path)
    return from_quaternion(_vector(entry["position"], 3, where, "position", path), quaternion)


def _tcp_pose(entry, where, path) -> np.ndarray:
    """T_base_ee of a tcp_pose [x, y, z, rx, ry, rz] (m, rotation vector in rad); InputError when the rotation is
    longer than any rotation vector needs (pi): then it holds degrees, or roll, pitch, yaw angles."""
    pose = _vector(entry["tcp_pose"], 6, where, "tcp_pose", path)
    rotation = pose[3:]
    length = float(np.linalg.norm(rotation))
    if length > MAX_ROTATION_VECTOR_RAD:
        hint = ("looks like degrees: give radians (and a rotation vector, not roll, pitch, yaw)"
                if np.abs(rotation).max() > 2 * np.pi else
                "looks like roll, pitch, yaw angles: tcp_pose takes a rotation vector (convert RPY to one)")
        raise InputError(f"{where}: tcp_pose rotation {np.round(rotation, 3).tolist()} is {length:.2f} rad long, "
                         f"more than pi, which no UR rotation vector is; it {hint}", path)
    return from_ur_pose(pose)


def _parse_robot_pose(entry, where, path) -> np.ndarray:
    forms = [k for k in ("tcp_pose", "T_base_ee", "position") if k in entry]
    if len(forms) != 1:
        raise InputError(f"{where}: give exactly one of tcp_pose, T_base_ee, or position + quaternion", path)
    if forms[0] == "tcp_pose":
        return _tcp_pose(entry, where, path)
    if forms[0] == "T_base_ee":
        return _matrix4(entry["T_base_ee"], where, "T_base_ee", path)
    return _position_quaternion(entry, where, path)


def _parse_camera_pose(entry, where, path) -> np.ndarray:
    if "T_cam_board" in entry:
        return _matrix4(entry["T_cam_board"], where, "T_cam_board", path)
    if "rvec" in entry and "tvec" in entry:
        return from_rvec_tvec(_vector(entry["rvec"], 3, where, "rvec", path), _vector(entry["tvec"], 3, where, "tvec", path))
    if "position" in entry:
        return _position_quaternion(entry, where, path)
    raise InputError(f"{where}: give T_cam_board, rvec + tvec, or position + quaternion", path)


def _check_translation(t, where, path) -> None:
    """InputError unless the translation t (m) is within MAX_PLAUSIBLE_TRANSLATION_M: millimetres, or absurd."""
    largest = np.abs(t).max()
    if largest <= MAX_PLAUSIBLE_TRANSLATION_M:
        return
    if largest <= MAX_MILLIMETRE_TRANSLATION:
        raise InputError(f"{where}: translation {np.round(t, 3).tolist()} looks like millimetres; give metres", path)
    raise InputError(f"{where}: translation {[float(f'{v:.3g}') for v in t]} is absurd: {largest:.3g} m, and "
                     f"{largest / 1000:.3g} m even as millimetres; check the file", path)


def _read_named_poses(path, what, parse, role, conventions) -> list[dict[str, np.ndarray]]:
    """{image name: pose} under each convention, the file read once; the first convention must be AS_DOCUMENTED
    (it checks every entry before another reading rewrites it)."""
    entries = pose_entries(path, role, what)
    readings: list[dict[str, np.ndarray]] = [{} for _ in conventions]
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise InputError(f"poses[{index}] must be a mapping (image: NAME and a pose), got {entry!r:.40}", path)
        if not isinstance(entry.get("image"), str) or not entry["image"]:
            cause = "lacks the key 'image'" if entry.get("image") is None else "has an empty or non-text 'image'"
            raise InputError(f"poses[{index}] (entry {index + 1}) {cause}: the image file name this pose belongs "
                             f"to", path)
        name = entry["image"]
        where = f"pose {name!r}"
        if name in readings[0]:
            raise InputError(f"{where} appears twice (duplicate image name)", path)
        for poses, convention in zip(readings, conventions):
            T = parse(_reinterpreted(entry, convention), where, path)
            _check_translation(T[:3, 3], where, path)
            poses[name] = invert(T) if convention.inverted else T
    return readings


def robot_pose_readings(path, conventions=()) -> list[dict[str, np.ndarray]]:
    """{image name: T_base_ee (4x4, metres)} of a poses.yaml as documented, then under each of `conventions` (the
    file is read once); every malformation raises InputError."""
    return _read_named_poses(path, "pose file", _parse_robot_pose, "robot", (AS_DOCUMENTED, *conventions))


def camera_pose_readings(path, conventions=()) -> list[dict[str, np.ndarray]]:
    """{image name: T_cam_board (4x4, metres)} of a camera-poses file as documented, then under each of
    `conventions`."""
    return _read_named_poses(path, "camera-poses file", _parse_camera_pose, "camera", (AS_DOCUMENTED, *conventions))


def read_robot_poses(path) -> dict[str, np.ndarray]:
    """Return {image name: T_base_ee (4x4, metres)} from a poses.yaml; every malformation raises InputError."""
    return robot_pose_readings(path)[0]


def read_camera_poses(path) -> dict[str, np.ndarray]:
    """Return {image name: T_cam_board (4x4, metres)} from a camera-poses file."""
    return camera_pose_readings(path)[0]
