"""Inputs shared by the hand-eye solve and its verification: pairing by name, and board views for a camera."""

from __future__ import annotations

from calib.errors import InputError
from calib.handeye.board_poses import make_right_handed
from calib.intrinsics.detect_views import detect_board_in_images
from calib.intrinsics.image_set import list_images


def pair_by_name(robot, other_names, poses_path, what):
    """Raise InputError listing every unpaired item when the pose names and `other_names` differ."""
    missing = sorted(set(other_names) - set(robot))
    extra = sorted(set(robot) - set(other_names))
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"{len(missing)} {what} without a pose: {', '.join(missing)}")
        if extra:
            parts.append(f"{len(extra)} pose(s) without {what.rstrip('s')}: {', '.join(extra)}")
        raise InputError("missing or extra pose entries; " + "; ".join(parts), poses_path)


def board_views_for_camera(images, board, camera, detector, camera_path):
    """Detect the board in the images; returns (paths, right-handed views, names where it was not found).

    The images must have the camera file's size. Only a symmetric board (checkerboard) needs its corner order made
    right-handed; the corners of ChArUco and AprilGrid boards carry ids that fix the board frame.
    """
    paths = list_images(images)
    detection = detect_board_in_images(paths, board, detector)
    if tuple(detection.image_size_px) != tuple(camera.image_size_px):
        w, h = detection.image_size_px
        cw, ch = camera.image_size_px
        raise InputError(f"intrinsics are for {cw}x{ch} images but the images are {w}x{h}", camera_path)
    views = [make_right_handed(v, board.pattern_size) for v in detection.views] if board.symmetric else detection.views
    return paths, views, detection.not_found_names
