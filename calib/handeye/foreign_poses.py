"""Pose files written by other tools, turned into our pose entries (`{"image": name, ...}` as in poses.yaml).

- CSV with a header `image,x,y,z,rx,ry,rz` (UR convention: metres, rotation vector in radians): robot poses.
- easy_handeye2 `.samples` (ROS 2; `samples:` list of `robot` / `tracking`, each `translation {x,y,z}` +
  `rotation {x,y,z,w}`): `robot` is T_base_effector, `tracking` is T_trackingbase_marker (eye-in-hand: the camera's
  pose of the board, T_cam_board). Entries are named `sample_000`, `sample_001`... in file order.
- MoveIt Calibration samples (a YAML list of `effector_wrt_world` / `object_wrt_sensor`, each 16 numbers of a 4x4
  matrix, row-major): T_base_ee and T_cam_board, named `sample_000`... in file order.
- geometry_msgs-style entries in our `poses:` list: `position: {x, y, z}` + `orientation: {x, y, z, w}`, optionally
  wrapped in `pose:` (a Pose or the pose of a PoseStamped).

`robot_entries` / `camera_entries` return our entries for either role; files in our own schema pass through.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from calib.errors import InputError
from calib.files import parse_yaml, read_text_limited

CSV_COLUMNS = ("image", "x", "y", "z", "rx", "ry", "rz")


def _sample_name(index: int) -> str:
    return f"sample_{index:03d}"


def _csv_entries(text: str, path) -> list[dict]:
    """Entries from a CSV with the CSV_COLUMNS header (extra columns ignored)."""
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise InputError("empty pose CSV", path)
    header = [cell.strip().lower() for cell in rows[0]]
    missing = [column for column in CSV_COLUMNS if column not in header]
    if missing:
        raise InputError(f"pose CSV header lacks {', '.join(missing)} (expected {','.join(CSV_COLUMNS)})", path)
    columns = [header.index(column) for column in CSV_COLUMNS]
    entries = []
    for number, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) < len(header):
            raise InputError(f"line {number}: {len(row)} fields, expected {len(header)}", path)
        try:
            values = [float(row[i]) for i in columns[1:]]
        except ValueError:
            raise InputError(f"line {number}: x..rz must be numbers, got {[row[i] for i in columns[1:]]}",
                             path) from None
        image = row[columns[0]].strip()
        if not image:
            raise InputError(f"line {number}: the image column is empty (the image file name of this pose)", path)
        entries.append({"image": image, "tcp_pose": values})
    return entries


def _xyz(mapping, keys, where, path) -> list:
    if not isinstance(mapping, dict) or any(k not in mapping for k in keys):
        raise InputError(f"{where} needs {', '.join(keys)}", path)
    return [mapping[k] for k in keys]


def _transform_entry(name: str, transform, where: str, path) -> dict:
    """A ROS Transform / Pose mapping (translation|position + rotation|orientation) as our position + quaternion."""
    if not isinstance(transform, dict):
        raise InputError(f"{where} must be a mapping", path)
    position = transform.get("translation", transform.get("position"))
    rotation = transform.get("rotation", transform.get("orientation"))
    return {"image": name, "position": _xyz(position, "xyz", f"{where} translation", path),
            "quaternion": _xyz(rotation, "xyzw", f"{where} rotation", path)}


def _matrix_entry(name: str, values, key: str, where: str, path) -> dict:
    if not isinstance(values, list) or len(values) != 16:
        raise InputError(f"{where}: {key} must be 16 numbers (a 4x4 matrix, row-major)", path)
    return {"image": name, key: [values[4 * r:4 * r + 4] for r in range(4)]}


def _easy_handeye2_entries(data: dict, role: str, path) -> list[dict]:
    samples = data["samples"]
    if not isinstance(samples, list) or not samples:
        raise InputError("easy_handeye2 samples: 'samples' must be a non-empty list", path)
    key = "robot" if role == "robot" else "tracking"
    entries = []
    for index, sample in enumerate(samples):
        if not isinstance(sample, dict) or key not in sample:
            raise InputError(f"samples[{index}] needs '{key}'", path)
        entries.append(_transform_entry(_sample_name(index), sample[key], f"samples[{index}].{key}", path))
    return entries


def _moveit_entries(samples: list, role: str, path) -> list[dict]:
    key, ours = ("effector_wrt_world", "T_base_ee") if role == "robot" else ("object_wrt_sensor", "T_cam_board")
    entries = []
    for index, sample in enumerate(samples):
        if not isinstance(sample, dict) or key not in sample:
            raise InputError(f"sample {index} needs '{key}' (MoveIt Calibration samples)", path)
        entries.append(_matrix_entry(_sample_name(index), sample[key], ours, f"sample {index}", path))
    return entries


def _geometry_msgs_entry(entry, path):
    """Our entry for a geometry_msgs-style one (position/orientation mappings, maybe under `pose:`), else as is."""
    if not isinstance(entry, dict):
        return entry
    pose = entry.get("pose", entry)
    if isinstance(pose, dict) and "pose" in pose and isinstance(pose["pose"], dict):  # a PoseStamped's pose
        pose = pose["pose"]
    if isinstance(pose, dict) and isinstance(pose.get("position"), dict) and "orientation" in pose:
        return _transform_entry(entry.get("image"), pose, f"pose {entry.get('image')!r}", path)
    return entry


def pose_entries(path, role: str, what: str) -> list[dict]:
    """Our pose entries (`image` + one pose form) from any supported file; `role` is 'robot' or 'camera'.

    InputError naming the file when it is none of the known formats.
    """
    path = Path(path)
    text = read_text_limited(path, what)
    if path.suffix.lower() == ".csv":
        if role != "robot":
            raise InputError(f"a pose CSV holds robot poses ({','.join(CSV_COLUMNS)}), not camera poses", path)
        return _csv_entries(text, path)
    if path.suffix.lower() == ".json":
        from calib.files import load_mapping

        data = load_mapping(path, what)
    else:
        data = parse_yaml(text, path, what)
    if isinstance(data, list) and data and isinstance(data[0], dict) and "effector_wrt_world" in data[0]:
        return _moveit_entries(data, role, path)
    if not isinstance(data, dict):
        raise InputError(f"malformed {what}: the top level must be a mapping", path)
    if "samples" in data and "poses" not in data:
        return _easy_handeye2_entries(data, role, path)
    entries = data.get("poses")
    if isinstance(entries, dict):
        lacks = "" if "image" in entries else "; and it lacks the key 'image' (the image file name of the pose)"
        raise InputError(f"'poses' holds one mapping ({', '.join(map(str, entries))}), not a list: start each "
                         f"entry with '- image: NAME'{lacks}", path)
    if not isinstance(entries, list) or not entries:
        raise InputError("'poses' must be a non-empty list (or give an easy_handeye2 .samples, a MoveIt "
                         "Calibration samples YAML or an image,x,y,z,rx,ry,rz CSV)", path)
    return [_geometry_msgs_entry(entry, path) for entry in entries]
