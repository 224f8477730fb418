"""Live capture of check views: the robot visits the stored check poses and the camera grabs a frame at each.

Check poses file (YAML): `check_poses:` a list of `{name: NAME, q: [q1..q6]}` (radians). The capture writes
`images/NAME.png` and a `poses.yaml` with each view's actual flange pose (`tcp_pose`) as the controller reports it
around the frame, in the schema `calib validate` and `calib drift` read.
"""

from __future__ import annotations

from pathlib import Path

import cv2

from calib.capture.session import flange_pose, grab_still, wait_steady
from calib.errors import InputError
from calib.files import atomic_write_bytes, atomic_write_text, dump_yaml, load_mapping
from calib.frame_sources.export import png_bytes
from calib.limits import JOINT_RAD
from calib.transforms import to_ur_pose


def read_check_poses(path) -> list[tuple[str, list]]:
    """[(name, q)] from a check poses file; every malformation raises InputError."""
    data = load_mapping(path, "check poses file")
    entries = data.get("check_poses")
    if not isinstance(entries, list) or not entries:
        raise InputError("'check_poses' must be a non-empty list", path)
    poses, names = [], set()
    for index, entry in enumerate(entries):
        name = entry.get("name") if isinstance(entry, dict) else None
        q = entry.get("q") if isinstance(entry, dict) else None
        if not isinstance(name, str) or not name or name in names:
            raise InputError(f"check_poses[{index}] needs a unique name", path)
        if not isinstance(q, list) or len(q) != 6:
            raise InputError(f"check pose {name!r}: q must be 6 joint angles in radians", path)
        names.add(name)
        poses.append((name, [JOINT_RAD.check(v, f"check pose {name!r}: q[{i}]", path) for i, v in enumerate(q)]))
    return poses


def capture_check_views(link, camera, check_poses, out_dir, speed=0.5, acceleration=0.5) -> tuple[Path, Path]:
    """Move through the check poses with `link` (a connected RobotLink), grab a frame at each from `camera` (a
    frame source, calib.frame_sources) once the arm is still, and write them with the flange pose read around the
    frame; returns (images folder, poses.yaml)."""
    out_dir = Path(out_dir)
    entries = []
    for name, q in check_poses:
        link.move_j(q, speed=speed, acceleration=acceleration)
        steady, since = wait_steady(link)
        frame, state = grab_still(link, camera, steady, since)
        atomic_write_bytes(out_dir / "images" / f"{name}.png", png_bytes(cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)))
        entries.append({"image": f"{name}.png", "tcp_pose": [float(v) for v in to_ur_pose(flange_pose(state))],
                        "timestamp_s": frame.timestamp_s})
    poses_path = out_dir / "poses.yaml"
    atomic_write_text(poses_path, dump_yaml({"poses": entries}))
    return out_dir / "images", poses_path
