"""What a pick leaves behind: one JSON line per pick appended to the log, and a PNG of what it saw and planned.

The log is append-only: each record is one line written with a single write on a file opened for appending and
flushed to disk, so earlier records are never rewritten and a crash leaves at most an unfinished last line.
The PNG has three panels: the colour frame with the detected tops (the chosen one in green), the completed depth,
and the planned TCP path seen from above with the racks and the detected tubes (with `grasp pick --views`, also the
views' cameras and the target's fused top with its ellipse of uncertainty).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np

from calib.files import atomic_write_bytes
from grasp.motion.planner import MotionPlan

PANEL_PX = (480, 360)
TOP_VIEW_M_PER_PX = 0.0015
ELLIPSE_SCALE = 20  # the fused top's ellipse of uncertainty is drawn this many times larger
SEGMENT_COLOURS = {"approach": (255, 160, 0), "descent": (0, 200, 255), "lift": (0, 255, 0), "retreat": (255, 0, 255),
                   "lower": (0, 128, 255), "raise": (200, 200, 200)}


def append_record(log_path, record: dict) -> None:
    """Append one JSON record as a line to the log (created when missing)."""
    path = Path(log_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = (json.dumps(record, sort_keys=True) + "\n").encode("utf-8")
    descriptor = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(descriptor, line)
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def read_records(log_path) -> list[dict]:
    """Every complete record of a log (an unfinished last line is skipped)."""
    out = []
    for line in Path(log_path).read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def _fit(image: np.ndarray) -> np.ndarray:
    """Resize a BGR image to the panel size."""
    return cv2.resize(image, PANEL_PX, interpolation=cv2.INTER_AREA)


def colour_panel(rgb, K, tubes, chosen: int | None) -> np.ndarray:
    """The colour frame with each detected top drawn as its circle and index (chosen in green, others yellow)."""
    image = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    for tube in tubes:
        x, y, z = tube.top.centre_cam_m
        u, v = K[0, 0] * x / z + K[0, 2], K[1, 1] * y / z + K[1, 2]
        radius = max(2, int(round(K[0, 0] * tube.radius_m / z)))
        colour = (0, 255, 0) if tube.index == chosen else (0, 220, 255)
        cv2.circle(image, (int(round(u)), int(round(v))), radius, colour, 2)
        cv2.putText(image, str(tube.index), (int(u) + radius, int(v) - radius), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    colour, 1)
    return _fit(image)


def depth_panel(depth_m) -> np.ndarray:
    """The completed depth as a colour map (near red, far blue; missing black)."""
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float32), nan=0.0)
    valid = depth > 0
    image = np.zeros((*depth.shape, 3), np.uint8)
    if valid.any():
        low, high = np.percentile(depth[valid], [1, 99])
        scaled = np.clip((depth - low) / max(high - low, 1e-6), 0, 1)
        image = cv2.applyColorMap((255 * (1 - scaled)).astype(np.uint8), cv2.COLORMAP_JET)
        image[~valid] = 0
    return _fit(image)


def top_view_panel(layout, tubes, segments, kinematics, chosen: int | None, looks: dict | None = None) -> np.ndarray:
    """The racks, the detected tubes and the planned TCP path, seen from above (base x right, y up); with the
    looks of `grasp pick --views`, each view's camera (a cross, numbered) and the target's fused top with its
    2-sigma ellipse magnified ELLIPSE_SCALE times."""
    width, height = PANEL_PX
    image = np.full((height, width, 3), 255, np.uint8)
    centre = (layout.source.T_base_rack[:2, 3] + layout.destination.T_base_rack[:2, 3]) / 2

    def pixel(xy):
        offset = (np.asarray(xy)[..., :2] - centre) / TOP_VIEW_M_PER_PX
        return np.stack([width / 2 + offset[..., 0], height / 2 - offset[..., 1]], -1).round().astype(np.int32)

    for rack in (layout.source, layout.destination):
        half = rack.size_m[:2] / 2
        corners = np.array([[-half[0], -half[1], 0, 1], [half[0], -half[1], 0, 1], [half[0], half[1], 0, 1],
                            [-half[0], half[1], 0, 1]]) @ rack.T_base_rack.T
        cv2.polylines(image, [pixel(corners)], True, (90, 90, 90), 1)
    for tube in tubes:
        colour = (0, 160, 0) if tube.index == chosen else (0, 140, 220)
        cv2.circle(image, tuple(pixel(tube.top_base_m)), max(1, int(tube.radius_m / TOP_VIEW_M_PER_PX)), colour, 1)
    for name, segment in segments:
        if isinstance(segment, MotionPlan):
            u = np.linspace(segment.spline.start, segment.spline.end, 60)
            path = kinematics.forward(segment.spline.position(u))[:, :3, 3]
            cv2.polylines(image, [pixel(path)], False, SEGMENT_COLOURS.get(name, (0, 0, 0)), 1)
    if looks:
        _draw_looks(image, pixel, looks)
    return image


def _draw_looks(image, pixel, looks: dict) -> None:
    """The views' cameras and the last fused top's magnified 2-sigma ellipse (see top_view_panel)."""
    for number, view in enumerate(looks["views"], 1):
        at = tuple(int(v) for v in pixel(view["camera_base_m"]))
        cv2.drawMarker(image, at, (200, 0, 200), cv2.MARKER_CROSS, 9, 1)
        cv2.putText(image, str(number), (at[0] + 5, at[1] - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (200, 0, 200), 1)
    fused = looks["fused"][-1]
    if fused["present"]:
        values, vectors = np.linalg.eigh(np.asarray(fused["covariance_xy_m2"]))
        axes = 2 * ELLIPSE_SCALE * np.sqrt(np.maximum(values, 0.0)) / TOP_VIEW_M_PER_PX
        angle = -np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))  # image y is up-down flipped
        centre = tuple(int(v) for v in pixel(fused["top_base_m"]))
        cv2.ellipse(image, centre, (max(1, int(axes[1])), max(1, int(axes[0]))), angle, 0, 360, (200, 0, 200), 1)
        cv2.putText(image, f"2 sigma x{ELLIPSE_SCALE}", (centre[0] + 8, centre[1] + 12), cv2.FONT_HERSHEY_SIMPLEX,
                    0.35, (200, 0, 200), 1)


def write_pick_png(path, rgb, K, depth_m, layout, tubes, segments, kinematics, chosen: int | None,
                   looks: dict | None = None) -> None:
    """The three panels side by side, written atomically as a PNG (looks: see top_view_panel)."""
    panels = np.hstack([colour_panel(rgb, K, tubes, chosen), depth_panel(depth_m),
                        top_view_panel(layout, tubes, segments, kinematics, chosen, looks)])
    ok, data = cv2.imencode(".png", panels)
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    atomic_write_bytes(path, data.tobytes())
