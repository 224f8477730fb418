"""Detecting the board in a set of image files, in parallel over all cores."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import cv2

from calib.errors import InputError, printable
from calib.intrinsics.image_set import read_gray_with_hash
from calib.views import ObservedView


@dataclass
class ImageOutcome:
    """What happened to one image: `view` is None when the board was not found or its detection was refused;
    `refused` then says why the corners found cannot be the board (a false grid)."""

    path: Path
    size_px: tuple[int, int]
    view: ObservedView | None
    refused: str | None = None

    @property
    def name(self) -> str:
        """The image's file name, printable (calib.errors.printable): the view's name."""
        return printable(self.path.name)


@dataclass
class DetectionRun:
    """The result of detecting the board over a set of images of one size (`image_size_px` = (width, height))."""

    image_size_px: tuple[int, int]
    outcomes: list[ImageOutcome] = field(default_factory=list)

    @property
    def views(self) -> list[ObservedView]:
        return [o.view for o in self.outcomes if o.view is not None]

    @property
    def not_found_names(self) -> list[str]:
        """The printable names of the images where the board was not found."""
        return [o.name for o in self.outcomes if o.view is None and o.refused is None]

    @property
    def refused(self) -> list[ImageOutcome]:
        """The images whose detection was refused as a false grid."""
        return [o for o in self.outcomes if o.refused is not None]


def _detect_one(path: Path, board, detector: str) -> ImageOutcome:
    gray, digest = read_gray_with_hash(path)
    detection = board.detect(gray, detector)
    size = (int(gray.shape[1]), int(gray.shape[0]))
    if detection is None:
        return ImageOutcome(path, size, None)
    refused = board.implausibility(gray, detection)
    if refused is not None:
        return ImageOutcome(path, size, None, refused)
    view = ObservedView(
        name=printable(path.name),
        image_points_px=detection.image_points_px,
        object_points_m=detection.object_points_m,
        method=detection.method,
        source_sha256=digest,
        corner_ids=detection.corner_ids,
    )
    return ImageOutcome(path, size, view)


MAX_REFUSED_FRACTION = 0.5  # more refused grids than this fraction of all grids found: the board is wrong


def _refuse_a_wrong_board(run: DetectionRun, board) -> None:
    """Raise InputError naming the images when most grids found are false: the board named is not the one seen."""
    refused = run.refused
    found = len(refused) + len(run.views)
    if not refused or len(refused) <= MAX_REFUSED_FRACTION * found:
        return
    raise InputError(
        f"{len(refused)} of the {found} grids found for the {board.label()} are not that board "
        f"(e.g. {refused[0].path.name}: {refused[0].refused}): check --board or --pattern",
        refused[0].path.parent,
    )


def detect_board_in_images(paths, board, detector="classic", jobs=None, on_image_done=None) -> DetectionRun:
    """Detect `board` in every image of `paths`, using `jobs` threads (default: all cores).

    OpenCV releases the GIL inside its detectors, so threads scale over cores. `on_image_done(outcome)` is called
    once per image as it finishes (for progress display). Raises InputError for unreadable images, mixed image
    sizes, or a board found in none of the images.
    """
    paths = [Path(p) for p in paths]
    jobs = jobs or os.cpu_count() or 1
    outcomes: list[ImageOutcome] = []
    opencv_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # one image per core; OpenCV's own threads would only compete with ours
    try:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            for outcome in pool.map(lambda p: _detect_one(p, board, detector), paths):
                if on_image_done is not None:
                    on_image_done(outcome)
                outcomes.append(outcome)
    finally:
        cv2.setNumThreads(opencv_threads)
    first = outcomes[0]
    for outcome in outcomes[1:]:
        if outcome.size_px != first.size_px:
            raise InputError(
                f"image size {outcome.size_px[0]}x{outcome.size_px[1]} differs from "
                f"{first.size_px[0]}x{first.size_px[1]} of {first.path.name}; one camera resolution per calibration",
                outcome.path,
            )
    run = DetectionRun(first.size_px, outcomes)
    _refuse_a_wrong_board(run, board)
    if not run.views:
        folder = paths[0].parent
        raise InputError(
            f"{board.label()} not found in any of the {len(paths)} images; check --board or --pattern "
            f"(inner corners, e.g. 9x6 for a 10x7-square board)",
            folder,
        )
    return run
