"""Training frames for the cue network: ClearGrasp-layout folders (our photoreal renders) read into memory once,
then random crops with augmentations that close the gap to real D435 images (colour jitter, blur, noise, gamma,
horizontal flips with the normals mirrored, depth dropout and noise, and crops without any depth). A folder that is still being rendered is
re-read by `refresh()`, so training can start while the data set grows."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calib.files import load_mapping
from grasp.depth.boundaries import CONTACT_LABEL, OCCLUSION_LABEL, outline_labels
from grasp.depth.cue_inputs import network_input
from grasp.depth.dataset import TUBES_SUFFIX, load_frame, open_dataset

@dataclass
class Sample:
    """One frame in memory: rgb uint8, raw depth float16 (m), mask uint8, boundary class uint8 (0 none,
    1 occlusion, 2 contact), normals float16 (ClearGrasp frame; zero where unknown)."""

    rgb: np.ndarray
    raw_depth: np.ndarray
    mask: np.ndarray
    boundary: np.ndarray
    normals: np.ndarray


def read_sample(dataset, files) -> Sample:
    """Load one frame of a data set as a Sample."""
    frame = load_frame(dataset, files)
    truth = frame.truth
    depth = np.nan_to_num(truth.depth, nan=0.0)
    outlines = truth.outlines if truth.outlines is not None else outline_labels(depth, truth.normals)
    normals = truth.normals if truth.normals is not None else np.zeros(depth.shape + (3,), np.float32)
    normals = np.where((depth > 0)[..., None], np.nan_to_num(normals), 0.0)
    return Sample(frame.rgb, frame.raw_depth.astype(np.float16), truth.mask.astype(np.uint8),
                  np.where(np.isin(outlines, (OCCLUSION_LABEL, CONTACT_LABEL)), outlines, 0).astype(np.uint8),
                  normals.astype(np.float16))


def _scene_index(prefix: str) -> int:
    """The scene number of a frame's prefix: P for P and for a multi-view scene's views P-vK."""
    return int(prefix.split("-")[0])


class FrameStore:
    """The frames of some folders, split by scene into training and validation (every tenth scene, with all its
    views, so that no validation scene is seen from another pose in training)."""

    def __init__(self, folders):
        self.folders = [Path(f) for f in folders]
        self.train: list[Sample] = []
        self.validation: list[Sample] = []
        self._seen: set[tuple[str, str]] = set()

    def refresh(self) -> int:
        """Read the frames written since the last call; returns how many were added."""
        added = 0
        for folder in self.folders:
            dataset = open_dataset(folder, written_marker=TUBES_SUFFIX)
            for files in dataset.frames:
                key = (str(folder), files.prefix)
                if key in self._seen:
                    continue
                self._seen.add(key)
                target = self.validation if _scene_index(files.prefix) % 10 == 0 else self.train
                target.append(read_sample(dataset, files))
                added += 1
        return added


def _jitter_colour(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Brightness, contrast, saturation, white balance, gamma, blur and noise (RGB uint8 -> uint8)."""
    image = rgb.astype(np.float32) / 255.0
    image = image * rng.uniform(0.6, 1.4) * rng.uniform(0.85, 1.15, 3)
    mean = image.mean()
    image = (image - mean) * rng.uniform(0.7, 1.3) + mean
    grey = image.mean(axis=2, keepdims=True)
    image = grey + (image - grey) * rng.uniform(0.5, 1.5)
    image = np.clip(image, 0, 1) ** rng.uniform(0.8, 1.25)
    if rng.random() < 0.5:
        image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.3, 1.2))
    image = image + rng.normal(0, rng.uniform(0.0, 0.03), image.shape)
    return (np.clip(image, 0, 1) * 255).astype(np.uint8)


def _perturb_depth(depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Extra dropout blobs and depth noise on the raw depth (m)."""
    depth = depth * (1 + rng.normal(0, 0.003, depth.shape))
    if rng.random() < 0.5:
        blobs = cv2.GaussianBlur(rng.standard_normal(depth.shape).astype(np.float32), (0, 0), 4.0)
        depth = np.where(blobs > np.quantile(blobs, 1 - rng.uniform(0.0, 0.08)), 0.0, depth)
    return depth.astype(np.float32)


def _resized(sample: Sample, size_px: tuple[int, int], colour_interpolation: int) -> list[np.ndarray]:
    """rgb, raw depth, mask, boundary and normals of a sample resized to size_px = (width, height): the colour
    with colour_interpolation, the labels and the depth nearest-neighbour (holes stay holes)."""
    return [cv2.resize(a, size_px, interpolation=i) for a, i in (
        (sample.rgb, colour_interpolation), (sample.raw_depth.astype(np.float32), cv2.INTER_NEAREST),
        (sample.mask, cv2.INTER_NEAREST), (sample.boundary, cv2.INTER_NEAREST),
        (sample.normals.astype(np.float32), cv2.INTER_NEAREST))]


DEPTH_DROPOUT = 0.4  # share of training crops seen without depth, so the network also works on colour alone


def augmented_crop(sample: Sample, size_px: tuple[int, int], rng: np.random.Generator):
    """A random crop of size_px = (width, height) with augmentations: (input C x H x W, mask H x W, boundary
    H x W, normals 3 x H x W) as numpy arrays."""
    height, width = sample.mask.shape
    w, h = size_px
    scale = rng.uniform(max(w / width, h / height), max(w / width, h / height) * 1.6)
    scaled = (max(w, int(round(width * scale))), max(h, int(round(height * scale))))
    pick = _resized(sample, scaled, cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    top, left = rng.integers(0, scaled[1] - h + 1), rng.integers(0, scaled[0] - w + 1)
    rgb, depth, mask, boundary, normals = (a[top:top + h, left:left + w] for a in pick)
    if rng.random() < 0.5:
        rgb, depth, mask, boundary, normals = (np.ascontiguousarray(a[:, ::-1]) for a in
                                               (rgb, depth, mask, boundary, normals))
        normals = normals * np.array([-1.0, 1.0, 1.0], np.float32)
    x = network_input(_jitter_colour(rgb, rng), None if rng.random() < DEPTH_DROPOUT else _perturb_depth(depth, rng))
    return x, mask.astype(np.float32), boundary.astype(np.int64), normals.transpose(2, 0, 1).astype(np.float32)


def full_frame(sample: Sample, size_px: tuple[int, int]):
    """The whole frame resized to size_px without augmentation (validation), same tuple as augmented_crop."""
    rgb, depth, mask, boundary, normals = _resized(sample, size_px, cv2.INTER_AREA)
    return (network_input(rgb, depth), mask.astype(np.float32), boundary.astype(np.int64),
            normals.transpose(2, 0, 1).astype(np.float32))


def describe_folder(folder) -> dict:
    """{folder, frames, seed, spp, mix} of a rendered folder (seed, samples per pixel and scene mix read from its
    first frame's record; None where the record predates them)."""
    dataset = open_dataset(folder, written_marker=TUBES_SUFFIX)
    record = {}
    if dataset.frames:
        record = load_mapping(Path(folder) / (dataset.frames[0].prefix + TUBES_SUFFIX), "frame record")
    return {"folder": str(folder), "frames": len(dataset.frames), "seed": record.get("seed"),
            "spp": record.get("spp"), "mix": record.get("mix")}
