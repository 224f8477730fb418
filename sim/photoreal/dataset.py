"""`grasp render-scenes`: photoreal frames in ClearGrasp's real-image layout (as grasp.depth.dataset reads it),
deterministic from (seed, frame index), resumable (a frame whose P-tubes.yaml exists, written last, is skipped) and
parallel over worker processes. Workers render and return a frame's (or scene's) files; the parent writes each as
one set (calib.files.write_file_set), so Ctrl-C, which ends the workers, never leaves part of a frame.

Per frame P: P-transparent-rgb-img.jpg (path-traced colour with the D435i colour camera's look),
P-transparent-depth-img.exr (the D435 model's raw depth), P-opaque-depth-img.exr, P-normals.exr, P-mask.png,
P-outlines.png, and P-tubes.yaml (seed, index, kind, spp, denoised when it was, mix, T_world_cam, the rack and the
tube tops in the camera frame).

With views K > 1 each scene is a rack seen from K eye-in-hand poses (scene.extra_views): view k is the frame
P-v{k} (view 0 is byte for byte the single-view frame P of a rack-only mix), and P-scene.yaml, written after its
views, holds the point they look at (target_m), the views' prefixes and T_world_cam and the world-frame truth
(truth.scene_truth); a scene whose
P-scene.yaml exists is skipped.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from calib.errors import InputError
from calib import interrupts
from calib.files import atomic_write_text, dump_yaml, write_file_set
from grasp.depth.boundaries import outline_labels
from grasp.depth.camera import cleargrasp_intrinsics_text
from grasp.depth.dataset import (INTRINSICS_FILE, MASK_SUFFIX, NORMALS_SUFFIX, OUTLINES_SUFFIX, RAW_DEPTH_SUFFIX,
                                 RGB_SUFFIXES, TRUE_DEPTH_SUFFIX, TUBES_SUFFIX)
from grasp.depth.images import exr_bytes, jpeg_bytes, rgb_png_bytes
from sim.photoreal.render import camera_look, load_denoiser, render_linear
from sim.photoreal.scene import SCENE_MIX, draw_scene, extra_views
from sim.photoreal.truth import (cast, cleargrasp_normals, matrix_record, rack_truth, scene_truth, tube_truth,
                                 vector_record)
from sim.tube_scenes import camera_intrinsics, sensor_depth

DEFAULT_SIZE_PX = (320, 240)
DEFAULT_SPP = 48
TRAINING_SEED = 20261216
HELD_OUT_SEED = 9001
SCENE_SUFFIX = "-scene.yaml"  # multi-view scenes: written after all their views
RACKS_ONLY = (1.0, 0.0, 0.0)  # the mix of multi-view scenes


def frame_prefix(index: int, view: int | None = None) -> str:
    """The file prefix of frame `index`, or of view `view` of multi-view scene `index`."""
    return f"{index:09d}" if view is None else f"{index:09d}-v{view}"


def _view_files(out_dir: Path, prefix: str, scene, rng, size_px, spp: int, render_seed: int, threads, header: dict,
                denoise: bool) -> dict:
    """The files of one frame of `scene` seen from scene.T_world_cam (path: bytes): its images (the camera's look
    and the raw depth drawn from rng) and last P-tubes.yaml (`header`, then the camera pose and the tubes and rack
    in its frame)."""
    intrinsics = camera_intrinsics(size_px)
    hits = cast(scene, intrinsics)
    background = cast(scene, intrinsics, with_transparent=False)
    normals = cleargrasp_normals(hits)
    truth_depth = np.where(np.isfinite(hits.depth), hits.depth, np.nan).astype(np.float32)
    linear = render_linear(scene, intrinsics, spp=spp, seed=render_seed, threads=threads, denoise=denoise)
    files = {
        out_dir / (prefix + RGB_SUFFIXES[0]): jpeg_bytes(camera_look(linear, rng)),
        out_dir / (prefix + RAW_DEPTH_SUFFIX): exr_bytes(sensor_depth(hits, background, normals, intrinsics, rng)),
        out_dir / (prefix + TRUE_DEPTH_SUFFIX): exr_bytes(truth_depth),
        out_dir / (prefix + NORMALS_SUFFIX): exr_bytes(normals),
        out_dir / (prefix + MASK_SUFFIX): rgb_png_bytes(((hits.tube >= 0) * 255).astype(np.uint8)),
        out_dir / (prefix + OUTLINES_SUFFIX): rgb_png_bytes(outline_labels(truth_depth, normals,
                                                                           3 if size_px[0] >= 480 else 2)),
    }
    record = {**header, "T_world_cam": matrix_record(scene.T_world_cam), "tubes": tube_truth(scene, hits)}
    rack = rack_truth(scene)
    if rack is not None:
        record["rack"] = rack
    files[out_dir / (prefix + TUBES_SUFFIX)] = dump_yaml(record).encode("utf-8")
    return files


def _header(seed: int, index: int, kind: str, spp: int, denoise: bool) -> dict:
    """The first keys of a frame's or scene's record."""
    return {"seed": seed, "index": index, "kind": kind, "spp": spp, **({"denoised": True} if denoise else {})}


def frame_files(out_dir: Path, index: int, seed: int, size_px=DEFAULT_SIZE_PX, spp: int = DEFAULT_SPP,
                threads: int | None = None, mix=SCENE_MIX, denoise: bool = False) -> dict:
    """Render frame `index` of `seed` (scene kinds drawn with the odds `mix`, see scene.draw_scene; denoised
    when asked, see render.render_linear); returns its files in out_dir (path: bytes)."""
    rng = np.random.default_rng([seed, index])
    scene = draw_scene(rng, mix)
    return _view_files(out_dir, frame_prefix(index), scene, rng, size_px, spp, index, threads,
                       {**_header(seed, index, scene.kind, spp, denoise), "mix": list(mix)}, denoise)


def scene_files(out_dir: Path, index: int, seed: int, views: int, size_px=DEFAULT_SIZE_PX, spp: int = DEFAULT_SPP,
                threads: int | None = None, denoise: bool = False) -> dict:
    """Render rack scene `index` of `seed` from `views` camera poses: view 0 the scene's own camera (its frame
    equals frame_files' with the mix RACKS_ONLY), views 1.. drawn after it by scene.extra_views, each with its own
    path-tracing seed; returns each view's files, then the scene file (path: bytes)."""
    rng = np.random.default_rng([seed, index])
    scene = draw_scene(rng, RACKS_ONLY)
    header = _header(seed, index, scene.kind, spp, denoise)
    frame_header = {**header, "mix": list(RACKS_ONLY)}
    files = _view_files(out_dir, frame_prefix(index, 0), scene, rng, size_px, spp, index, threads, frame_header,
                        denoise)
    poses = [scene.T_world_cam, *extra_views(rng, scene, views - 1)]
    render_seeds = rng.integers(0, 2 ** 31, views - 1)
    for view in range(1, views):
        files.update(_view_files(out_dir, frame_prefix(index, view), replace(scene, T_world_cam=poses[view]), rng,
                                 size_px, spp, int(render_seeds[view - 1]), threads, frame_header, denoise))
    record = {**header, "target_m": vector_record(scene.target),
              "views": [{"prefix": frame_prefix(index, view), "T_world_cam": matrix_record(pose)}
                        for view, pose in enumerate(poses)], **scene_truth(scene)}
    files[out_dir / (frame_prefix(index) + SCENE_SUFFIX)] = dump_yaml(record).encode("utf-8")
    return files


def _render_one(job) -> tuple[str, dict]:
    """A job's prefix and files (in a worker process or in this one)."""
    out_dir, index, seed, size_px, spp, threads, mix, views, denoise = job
    if views == 1:
        return frame_prefix(index), frame_files(Path(out_dir), index, seed, size_px, spp, threads, mix, denoise)
    return frame_prefix(index), scene_files(Path(out_dir), index, seed, views, size_px, spp, threads, denoise)


def pending_frames(out_dir: Path, count: int, start: int = 0, views: int = 1) -> list[int]:
    """Indices in [start, start + count) not written yet: frames without their P-tubes.yaml, or with views > 1
    scenes without their P-scene.yaml."""
    marker = TUBES_SUFFIX if views == 1 else SCENE_SUFFIX
    return [i for i in range(start, start + count) if not (out_dir / (frame_prefix(i) + marker)).exists()]


def render_scenes(out_dir, count: int, seed: int, jobs: int = 1, size_px=DEFAULT_SIZE_PX, spp: int = DEFAULT_SPP,
                  start: int = 0, progress=None, mix=SCENE_MIX, views: int = 1, denoise: bool = False) -> list[str]:
    """Write frames start..start+count-1 of `seed` into out_dir (skipping those already written) with `jobs`
    worker processes, or with views > 1 as many rack scenes of `views` frames each (InputError when `mix` gives
    racks no odds); denoised when asked (InputError without pyoidn). Calls progress(prefix) after each frame or
    scene. Returns the prefixes written now. The frames are written one set each by this process; on Ctrl-C the
    workers (which ignore SIGINT) are terminated, and the frames written so far stay for a rerun to resume."""
    if views < 1:
        raise InputError(f"--views must be at least 1 (got {views})")
    if views > 1 and not mix[0] > 0:
        raise InputError(f"--views {views} renders rack scenes only, but --mix {','.join(f'{v:g}' for v in mix)} gives "
                         f"racks no odds")
    if denoise:
        load_denoiser()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / INTRINSICS_FILE, cleargrasp_intrinsics_text(camera_intrinsics(size_px), "D435i"))
    todo = pending_frames(out_dir, count, start, views)
    threads = max(1, (os.cpu_count() or 1) // max(jobs, 1))
    work = [(str(out_dir), i, seed, tuple(size_px), spp, threads, tuple(mix), views, denoise) for i in todo]
    written = []
    with contextlib.ExitStack() as stack:
        if jobs <= 1:
            results = map(_render_one, work)
        else:
            with interrupts.deferred():  # a Ctrl-C while the workers start is raised once they can be terminated
                pool = stack.enter_context(multiprocessing.get_context("spawn").Pool(jobs, interrupts.ignore_in_worker))
            results = pool.imap_unordered(_render_one, work)
        for prefix, files in results:
            write_file_set(files)
            written.append(prefix)
            progress and progress(prefix)
    return written
