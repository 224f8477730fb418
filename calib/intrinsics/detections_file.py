"""Reading corner detections made by another detector (YAML or JSON).

Schema: `image_size: [width, height]` (px) and `views:`, a list of mappings with `name`, `image_points` (N x 2, px)
and `object_points` (N x 3, metres, in the target's own frame; a planar target must lie in z = 0).
"""

from __future__ import annotations

import numpy as np

from calib.errors import InputError
from calib.files import load_mapping
from calib.image_limits import check_image_size
from calib.views import ObservedView


def _points(entry, key, columns, where, path) -> np.ndarray:
    try:
        array = np.asarray(entry.get(key), dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {key} holds non-numbers", path) from None
    if array.ndim != 2 or array.shape[1] != columns or array.shape[0] < 4 or not np.all(np.isfinite(array)):
        raise InputError(f"{where}: {key} must be a list of at least 4 [{', '.join('xyz'[:columns])}] rows", path)
    return array


def load_detections(path) -> tuple[tuple[int, int], list[ObservedView]]:
    """Return ((width, height) px, views) from a detections file; every malformation raises InputError."""
    data = load_mapping(path, "detections file")
    size = data.get("image_size")
    if (
        not isinstance(size, list)
        or len(size) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)
    ):
        raise InputError("image_size must be [width, height] in pixels", path)
    check_image_size(size[0], size[1], path, "image_size")
    entries = data.get("views")
    if not isinstance(entries, list) or not entries:
        raise InputError("views must be a non-empty list", path)
    views, names = [], set()
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise InputError(f"views[{index}] needs a name", path)
        where = f"view {entry['name']!r}"
        if entry["name"] in names:
            raise InputError(f"{where} appears twice", path)
        names.add(entry["name"])
        image_points = _points(entry, "image_points", 2, where, path)
        object_points = _points(entry, "object_points", 3, where, path)
        if image_points.shape[0] != object_points.shape[0]:
            raise InputError(f"{where}: {len(image_points)} image points but {len(object_points)} object points", path)
        if np.abs(object_points[:, 2]).max() > 1e-9:
            raise InputError(f"{where}: object_points must lie in the board plane z = 0", path)
        if np.abs(object_points).max() > 10:
            raise InputError(f"{where}: object_points larger than 10 m look like millimetres; give metres", path)
        views.append(ObservedView(entry["name"], image_points, object_points, method="external"))
    return (size[0], size[1]), views
