"""`calib frames export`: a frame source's frames as plain files, the input OpenCV and mrcal tools expect.

Writes OUT/images/frame_NNNNNN.png (colour), OUT/depth/frame_NNNNNN.png (16-bit, millimetres, 0 = no depth),
OUT/frames.yaml (per frame: image name, frame number, timestamp in s) and, when the source knows them, the
device's factory intrinsics as OUT/factory_camera.yaml (ROS camera_info keys). Every file is written atomically.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from calib.errors import InputError
from calib.files import atomic_write_bytes, atomic_write_text, dump_yaml, utc_now_iso
from calib.frame_sources.realsense import RecordingEnded

FRAMES_FILE, FACTORY_CAMERA_FILE = "frames.yaml", "factory_camera.yaml"


def png_bytes(image: np.ndarray) -> bytes:
    """PNG encoding of a grey/BGR uint8 or a uint16 image."""
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise InputError(f"cannot encode a {image.shape} {image.dtype} image as PNG")
    return data.tobytes()


def depth_png_bytes(depth_m) -> bytes:
    """16-bit PNG of a depth image in millimetres (metres in, 0 or non-finite = no depth)."""
    return png_bytes(np.clip(np.round(np.nan_to_num(depth_m) * 1000.0), 0, 65535).astype(np.uint16))


def named_outputs(out_dir) -> dict:
    """The files of an export whose names do not depend on the frames, by what they are (checked before it
    starts)."""
    out_dir = Path(out_dir)
    return {f"{name} in --out": out_dir / name for name in (FRAMES_FILE, FACTORY_CAMERA_FILE)}


def export_frames(source, out_dir, every: int = 1, limit: int | None = None, on_frame=None) -> Path:
    """Write every `every`-th frame of `source` (at most `limit`) until it ends; returns OUT/frames.yaml.

    `on_frame(name, frame)` is called after each written frame. A recording that ends finishes the export; a live
    source needs `limit`."""
    if every < 1 or (limit is not None and limit < 1):
        raise InputError("--every and --limit must be at least 1")
    out_dir = Path(out_dir)
    entries, index = [], 0
    while limit is None or len(entries) < limit:
        try:
            frame = source.grab()
        except RecordingEnded:
            break
        index += 1
        if (index - 1) % every:
            continue
        name = f"frame_{frame.frame_number:06d}.png"
        atomic_write_bytes(out_dir / "images" / name, png_bytes(cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)))
        if frame.depth_m is not None:
            atomic_write_bytes(out_dir / "depth" / name, depth_png_bytes(frame.depth_m))
        entries.append({"image": name, "frame_number": int(frame.frame_number), "timestamp_s": frame.timestamp_s})
        if on_frame:
            on_frame(name, frame)
    if not entries:
        raise InputError(f"camera {source.spec}: no frames to export")
    factory = getattr(source, "factory_camera_mapping", None)
    if factory is not None:
        atomic_write_text(out_dir / FACTORY_CAMERA_FILE, dump_yaml(factory()))
    frames_path = out_dir / FRAMES_FILE
    atomic_write_text(frames_path, dump_yaml({"source": source.spec, "exported": utc_now_iso(), "frames": entries}))
    return frames_path
