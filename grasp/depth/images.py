"""Image files of the depth pipeline: half-float OpenEXR (ClearGrasp's depth and normals), PNG/JPEG, and .npy.

Every reader raises calib.errors.InputError with the file and the cause; every writer is atomic (a reader never
sees a half-written file). Depth is in metres, normals are unit vectors, colour is RGB uint8.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np

from calib.errors import InputError
from calib.file_names import regular_file_size
from calib.files import atomic_write_bytes
from calib.image_limits import check_image_size, read_image_file

PNG_DEPTH_UNIT_M = 0.001  # a 16-bit depth PNG holds millimetres, as the RealSense SDK writes it


def read_exr(path, what: str = "EXR image") -> np.ndarray:
    """Read an OpenEXR file as float32: H x W for one channel, H x W x C for an RGB(A) group."""
    import OpenEXR

    path = Path(path)
    regular_file_size(path, what)
    try:
        with OpenEXR.File(str(path)) as exr:
            channels = exr.channels()
            pixels = [channel.pixels for channel in channels.values()]
    except Exception as exc:  # OpenEXR raises plain RuntimeError/OSError subclasses for bad files
        raise InputError(f"cannot read {what}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}",
                         path) from None
    if not pixels or pixels[0] is None:
        raise InputError(f"{what} holds no pixel channels", path)
    return np.asarray(pixels[0], dtype=np.float32)


def exr_bytes(image: np.ndarray, half: bool = True) -> bytes:
    """The OpenEXR file of an H x W (channel 'R', as ClearGrasp's loader reads it) or H x W x 3 ('RGB') image,
    ZIP-compressed."""
    import OpenEXR

    array = np.ascontiguousarray(image, dtype=np.float16 if half else np.float32)
    name = "R" if array.ndim == 2 else "RGB"
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp) / "image.exr"
        with OpenEXR.File(header, {name: array}) as exr:
            exr.write(str(scratch))
        return scratch.read_bytes()


def write_exr(path, image: np.ndarray, half: bool = True) -> None:
    """Write an image as OpenEXR (see exr_bytes) atomically."""
    atomic_write_bytes(path, exr_bytes(image, half))


def read_image(path, what: str, flags=cv2.IMREAD_UNCHANGED) -> np.ndarray:
    """Read a PNG/JPEG with OpenCV; a missing, unreadable, too large (calib.image_limits.read_image_file) or
    undecodable file is an InputError."""
    data = read_image_file(path, what)
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags) if data else None
    if image is None:
        raise InputError(f"cannot decode {what}", path)
    check_image_size(image.shape[1], image.shape[0], path, what)
    return image


def read_rgb(path) -> np.ndarray:
    """Read a colour image as H x W x 3 RGB uint8."""
    image = read_image(path, "RGB image", cv2.IMREAD_COLOR)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_mask(path) -> np.ndarray:
    """Read a 1- or 3-channel (or RGBA) mask image as H x W bool (any non-zero channel is 'in')."""
    image = read_image(path, "mask image")
    return image.reshape(image.shape[0], image.shape[1], -1)[..., :3].max(axis=2) > 0


def read_depth(path, png_unit_m: float = PNG_DEPTH_UNIT_M) -> np.ndarray:
    """Read a depth image in metres (float32, H x W): .exr/.npy hold metres, a 16-bit .png holds png_unit_m units."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".exr":
        depth = read_exr(path, "depth image")
    elif suffix == ".npy":
        regular_file_size(path, "depth image")
        depth = _read_depth_array(path)
    elif suffix == ".png":
        depth = read_image(path, "depth image")
        if depth.dtype != np.uint16:
            raise InputError(f"a depth PNG must be 16-bit (got {depth.dtype}, {depth.ndim} dims)", path)
        depth = depth.astype(np.float32) * png_unit_m
    else:
        raise InputError("depth image must be .exr (metres), .npy (metres) or a 16-bit .png (millimetres)", path)
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim == 3:
        depth = depth[..., 0]
    if depth.ndim != 2:
        raise InputError(f"depth image must be 2-D, got shape {depth.shape}", path)
    check_image_size(depth.shape[1], depth.shape[0], path, "depth image")
    return depth


def _read_depth_array(path: Path) -> np.ndarray:
    """A numeric .npy array (metres), its shape checked from the header before the data are read."""
    try:
        depth = np.load(path, allow_pickle=False, mmap_mode="r")
    except (OSError, ValueError, EOFError) as exc:
        cause = str(exc).splitlines()[0] if str(exc) else "empty or truncated file"
        raise InputError(f"cannot read depth array: {cause}", path) from None
    if depth.dtype.kind not in "fiu":
        raise InputError(f"depth array has dtype {depth.dtype}; expected numbers", path)
    if depth.ndim not in (2, 3):
        raise InputError(f"depth image must be 2-D, got shape {depth.shape}", path)
    check_image_size(depth.shape[1], depth.shape[0], path, "depth image")
    return np.array(depth)


def write_depth(path, depth_m: np.ndarray) -> None:
    """Write depth (metres): .exr as float32, .npy as float32, .png as uint16 millimetres (0 = unknown)."""
    path = Path(path)
    suffix = path.suffix.lower()
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    if suffix == ".exr":
        write_exr(path, depth, half=False)
    elif suffix == ".npy":
        with tempfile.TemporaryFile() as stream:
            np.save(stream, depth)
            stream.seek(0)
            atomic_write_bytes(path, stream.read())
    elif suffix == ".png":
        write_png(path, np.clip(np.round(depth / PNG_DEPTH_UNIT_M), 0, 65535).astype(np.uint16))
    else:
        raise InputError("output depth must be .exr, .npy or .png", path)


def rgb_png_bytes(image: np.ndarray) -> bytes:
    """The PNG file of a uint8 or uint16 image (3-channel images are RGB)."""
    array = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, data = cv2.imencode(".png", array)
    if not ok:
        raise InputError(f"cannot encode a {image.shape} {image.dtype} image as PNG")
    return data.tobytes()


def write_png(path, image: np.ndarray) -> None:
    """Write a PNG (uint8 or uint16; 3-channel images are RGB) atomically."""
    atomic_write_bytes(path, rgb_png_bytes(image))


def jpeg_bytes(rgb: np.ndarray, quality: int = 95) -> bytes:
    """The JPEG file of an RGB uint8 image."""
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise InputError(f"cannot encode a {rgb.shape} {rgb.dtype} image as JPEG")
    return data.tobytes()


def write_jpeg(path, rgb: np.ndarray, quality: int = 95) -> None:
    """Write an RGB uint8 image as JPEG atomically."""
    atomic_write_bytes(path, jpeg_bytes(rgb, quality))
