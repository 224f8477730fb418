"""The hand-eye result as ROS 2 publishes it: a static_transform_publisher command and a Python launch snippet.

The transform is X (T_ee_cam eye-in-hand, T_base_cam eye-to-hand): the pose of the child frame (the camera's
optical frame) in the parent frame (the flange `tool0`, or the robot `base`), in metres and a unit quaternion,
as tf2 takes it (`--frame-id` parent, `--child-frame-id` child; ROS 2 Humble and later).

Frame names are checked first (check_frames): tf2 refuses an empty frame id and one that starts with '/', and
ignores a transform whose child is its parent; we also allow only the characters of ROS names plus '.' and '-'
(letters, digits, `_ / . -`), so that the printed shell command and launch file stay valid as printed.
"""

from __future__ import annotations

import re

from calib.errors import InputError
from calib.transforms import quaternion_xyzw

DEFAULT_CHILD_FRAME = "camera_color_optical_frame"
DEFAULT_PARENT_FRAMES = {"eye-in-hand": "tool0", "eye-to-hand": "base"}
_NOT_IN_FRAME_NAMES = re.compile(r"[^A-Za-z0-9_./-]")


def check_frames(parent: str, child: str) -> None:
    """InputError naming the option (--parent-frame, --child-frame) unless both are frame names tf2 takes (see
    the module docstring) and the child is not the parent."""
    for option, name in (("--parent-frame", parent), ("--child-frame", child)):
        if not name:
            raise InputError(f"{option} is empty: tf2 frame ids cannot be empty")
        if name.startswith("/"):
            raise InputError(f"{option} {name!r}: tf2 frame ids cannot start with a '/' (give {name.lstrip('/')!r})")
        bad = _NOT_IN_FRAME_NAMES.search(name)
        if bad:
            raise InputError(f"{option} {name!r}: {bad.group()!r} is not allowed in a frame name (letters, digits "
                             f"and _ / . - only)")
    if parent == child:
        raise InputError(f"--child-frame {child!r} is the parent frame too: tf2 ignores a transform from a frame to "
                         f"itself")


def _arguments(X, parent: str, child: str) -> list[str]:
    """static_transform_publisher's named arguments for X (4x4, metres)."""
    x, y, z = (f"{float(v):.9f}" for v in X[:3, 3])
    qx, qy, qz, qw = (f"{float(v):.12f}" for v in quaternion_xyzw(X))
    return ["--x", x, "--y", y, "--z", z, "--qx", qx, "--qy", qy, "--qz", qz, "--qw", qw,
            "--frame-id", parent, "--child-frame-id", child]


def static_publisher_command(X, parent: str, child: str) -> str:
    """The shell command that publishes X from `parent` to `child` on /tf_static."""
    return "ros2 run tf2_ros static_transform_publisher " + " ".join(_arguments(X, parent, child))


def launch_snippet(X, parent: str, child: str) -> str:
    """A Python launch file that publishes the same static transform."""
    arguments = ", ".join(f'"{a}"' for a in _arguments(X, parent, child))
    return "\n".join([
        "from launch import LaunchDescription",
        "from launch_ros.actions import Node",
        "",
        "",
        "def generate_launch_description():",
        "    return LaunchDescription([",
        "        Node(package=\"tf2_ros\", executable=\"static_transform_publisher\", "
        f"name=\"{child}_static_tf\",",
        f"             arguments=[{arguments}]),",
        "    ])",
    ])
