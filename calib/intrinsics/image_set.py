"""Finding and reading the calibration images named by a folder or a glob."""

from __future__ import annotations

import glob
import hashlib
import os
from pathlib import Path

from calib.errors import InputError, printable
from calib.file_names import not_a_file
from calib.image_limits import check_image_size, read_image_file

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
_GLOB_CHARACTERS = set("*?[")


def _skip_reason(path: Path) -> str | None:
    """Why a listed file is not read as an image (a hidden file, e.g. macOS's ._NAME resource forks, or not a
    regular file: see calib.file_names.not_a_file), or None."""
    if path.name.startswith("."):
        return "hidden file"
    return not_a_file(path)


def find_images(spec) -> tuple[list[Path], list[tuple[Path, str]]]:
    """The image files named by `spec`, sorted by name, and the files skipped with the reason for each.

    `spec` is a folder (its files with an image extension; other files are ignored) or a glob pattern. Hidden
    files, dangling symlinks, symlink loops, folders, FIFOs and devices are skipped (never opened). InputError when
    nothing is left, naming what was skipped.
    """
    spec = str(spec)
    path = Path(spec)
    if os.path.isdir(path):
        candidates = [p for p in path.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS]
        empty = f"no images ({', '.join(IMAGE_EXTENSIONS)}) in this folder"
    elif _GLOB_CHARACTERS & set(spec):
        candidates, path = [Path(p) for p in glob.glob(spec)], spec
        empty = "no files match this pattern"
    else:
        cause = not_a_file(path)
        if cause is None:
            return [path], []
        raise InputError("folder not found" if cause == "not found" else cause, path)
    images, skipped = [], []
    for candidate in sorted(candidates):
        reason = _skip_reason(candidate)
        if reason is None:
            images.append(candidate)
        else:
            skipped.append((candidate, reason))
    if not images:
        raise InputError(empty + "".join(f"; skipped {printable(p.name)}: {why}" for p, why in skipped), path)
    _refuse_duplicate_names(images, spec)
    return images, skipped


def list_images(spec) -> list[Path]:
    """The image files named by `spec` (see find_images), without the skipped ones."""
    return find_images(spec)[0]


def _refuse_duplicate_names(images: list[Path], spec: str) -> None:
    """InputError when two files of a glob share a name (views and poses are paired by name)."""
    seen = {}
    for image in images:
        if image.name in seen:
            raise InputError(f"two images named {image.name} ({seen[image.name]} and {image.parent}); views are "
                             "paired and recorded by name, so names must be unique", spec)
        seen[image.name] = image.parent


def read_gray_with_hash(path) -> tuple[np.ndarray, str]:
    """Read an image file as grey uint8 and return it with the sha256 of the file's bytes (read once).

    A missing, unreadable, too large or corrupt file raises InputError (see calib.image_limits.read_image_file).
    """
    import cv2  # here, not at the top: listing images (and refusing a missing folder) stays fast
    import numpy as np

    data = read_image_file(path)
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_GRAYSCALE) if data else None
    if image is None:
        raise InputError("unreadable or corrupt image", path)
    check_image_size(image.shape[1], image.shape[0], path)
    return image, hashlib.sha256(data).hexdigest()

