"""The tube finder on files: read and check a depth image and its intrinsics, list the tube tops."""

from __future__ import annotations

from grasp.depth.camera import read_intrinsics
from grasp.depth.checks import check_depth_metres
from grasp.depth.images import read_depth
from grasp.tubes.tops import TubeTop, TubeTopOptions, find_tube_tops


def tube_tops_from_files(depth_path, intrinsics_path, options: TubeTopOptions = TubeTopOptions()) -> list[TubeTop]:
    """Every tube top in a (completed) depth image, highest first; InputError on bad files, TubeRefusal when no
    tube can be trusted."""
    depth = read_depth(depth_path)
    check_depth_metres(depth, depth_path)
    intrinsics = read_intrinsics(intrinsics_path)
    intrinsics.check_image(depth.shape, intrinsics_path)
    return find_tube_tops(depth, intrinsics, options)
