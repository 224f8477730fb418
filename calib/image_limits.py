"""The image sizes every command accepts, checked from the file header before anything is decoded.

Below MIN_SIDE_PX no board or tube can be found (and OpenCV's detectors fail with their own errors); above
MAX_PIXELS (25 megapixels, e.g. 6000x4000) decoding and detection take minutes and gigabytes. Both are refused
with one line naming the file. An image file above MAX_IMAGE_FILE_BYTES (200 MiB; an uncompressed 25-megapixel
16-bit RGB image is 150 MB) is refused before it is read into memory.
"""

from __future__ import annotations

import io
from pathlib import Path

from calib.errors import InputError
from calib.file_names import regular_file_size

MIN_SIDE_PX = 32
MAX_PIXELS = 25_000_000
MAX_IMAGE_FILE_BYTES = 200 * 2**20


def check_image_size(width: int, height: int, path, what: str = "image") -> None:
    """InputError naming the file unless width x height (px) is within MIN_SIDE_PX and MAX_PIXELS."""
    if min(width, height) < MIN_SIDE_PX:
        raise InputError(f"{what} is {width}x{height} px, too small (at least {MIN_SIDE_PX} px per side)", path)
    if width * height > MAX_PIXELS:
        raise InputError(f"{what} is {width}x{height} px, above the {MAX_PIXELS / 1e6:.0f} megapixel limit", path)


def header_size_px(data: bytes) -> tuple[int, int] | None:
    """(width, height) in px read from an encoded image's header without decoding it; None when not recognised."""
    from PIL import Image

    Image.MAX_IMAGE_PIXELS = None  # our own limit applies, on the header alone
    try:
        with Image.open(io.BytesIO(data)) as image:
            return image.size
    except Exception:  # noqa: BLE001 - PIL raises many types for files it does not know; OpenCV decides then
        return None


def check_encoded_image(data: bytes, path, what: str = "image") -> None:
    """Check an encoded image's size from its header (see check_image_size); unknown headers are left to the decoder."""
    size = header_size_px(data)
    if size is not None:
        check_image_size(size[0], size[1], path, what)


def read_image_file(path, what: str = "image") -> bytes:
    """The bytes of an image file, its size checked (header and MAX_IMAGE_FILE_BYTES) before it is decoded.

    InputError naming the file when it is missing, not a regular file (never opened then: a FIFO would block), too
    large or unreadable.
    """
    size = regular_file_size(path, what)
    if size > MAX_IMAGE_FILE_BYTES:
        raise InputError(f"{what} file is {size / 2**20:.0f} MiB, above the {MAX_IMAGE_FILE_BYTES >> 20} MiB limit",
                         path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {what}: {exc.strerror}", path) from None
    check_encoded_image(data, path, what)
    return data
