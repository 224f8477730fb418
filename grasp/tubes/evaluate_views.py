"""The multi-view tube fusion (grasp.tubes.locate) measured on rack scenes seen from several poses (`grasp
render-scenes --views K`: per scene its views as frames P-v0.. and P-scene.yaml with the world-frame truth).

The world frame of a scene is the robot base. Each view's flange pose is T_world_cam @ inv(T_ee_cam) for a given
true mount T_ee_cam; the fusion is given the mount with an injected error (a pose perturbation, one per scene,
drawn from a hand-eye calibration's 1-sigma), so that the hand-eye error a real calibration leaves is in the
figures. Per cue source and view count K (the first K views of each scene):
- recall: of the tubes whose top is seen in at least min(2, K) of the K views, the share declared present with
  the top within FOUND_M of the truth; also the share declared present at all;
- the median and 95th percentile top-centre error of the tubes declared present;
- the tops declared in empty holes;
- the calibration curve: the error against the fused 1-sigma (the larger of horizontal and vertical).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calib.files import load_mapping
from calib.transforms import from_ur_pose, invert
from grasp.depth.dataset import load_frame, open_dataset
from grasp.pick.layout import RackLayout, layout_from_mapping
from grasp.tubes.locate import ViewCues, locate_tubes, view_cues
from grasp.tubes.multiview import View
from grasp.tubes.sigma_scale import TOP, coverage, fit_sigma_scale, mahalanobis_squared

SCENE_SUFFIX = "-scene.yaml"
VISIBLE_TOP_PX = 10  # a view sees a tube's top when this many pixels of its top band are its first hits
FOUND_M = 0.005
SIGMA_BINS_M = (0.0, 0.0005, 0.001, 0.002, 0.005, np.inf)


@dataclass(frozen=True)
class MultiViewScene:
    """One scene: its name, the source rack (a RackLayout), the true tubes by hole ((row, col) -> top centre, m),
    the empty holes, and its views as (frame prefix, T_world_cam, the holes whose top that view sees)."""

    name: str
    rack: RackLayout
    tops: dict
    empty: set
    views: list


def read_scene(folder: Path, scene_file: Path) -> MultiViewScene:
    """A scene from its P-scene.yaml and its views' P-tubes.yaml (which of its tops each view sees)."""
    data = load_mapping(scene_file, "scene file")
    rack = layout_from_mapping({"source": data["rack"], "destination": data["rack"]}, scene_file).source
    tops = {tuple(t["hole"]): np.array(t["top_centre_m"], dtype=float) for t in data["tubes"]}
    views = []
    for entry in data["views"]:
        record = load_mapping(folder / (entry["prefix"] + "-tubes.yaml"), "frame record")
        seen = {tuple(t["hole"]) for t in record["tubes"] if t["visible_top_px"] >= VISIBLE_TOP_PX}
        views.append((entry["prefix"], np.array(entry["T_world_cam"], dtype=float), seen))
    return MultiViewScene(scene_file.name[:-len(SCENE_SUFFIX)], rack, tops, {tuple(h) for h in data["empty_holes"]},
                          views)


def scene_files(folder) -> list[Path]:
    """The scene files of a multi-view render folder, in order."""
    return sorted(Path(folder).glob("*" + SCENE_SUFFIX))


def scene_cues(dataset, scene: MultiViewScene, method, T_ee_cam, handeye_delta, handeye_sigma) -> list[ViewCues]:
    """Every view of the scene with the cues and completed depth of `method` (a grasp.depth.evaluate.Method with
    cues): the flange pose from the true mount T_ee_cam, the fusion's mount perturbed by handeye_delta ([dx, dy, dz,
    rx, ry, rz], m and rad) and its 1-sigmas handeye_sigma (m, rad)."""
    files = {f.prefix: f for f in dataset.frames}
    T_ee_cam_used = np.asarray(T_ee_cam) @ from_ur_pose(handeye_delta)
    out = []
    for prefix, T_world_cam, _ in scene.views:
        frame = load_frame(dataset, files[prefix])
        view = View.calibrated(prefix, frame.intrinsics, T_world_cam @ invert(T_ee_cam), T_ee_cam_used,
                               handeye_sigma[0], handeye_sigma[1])
        out.append(view_cues(method, view, frame))
    return out


def score(scene: MultiViewScene, results, views: int) -> dict:
    """One scene's fused holes (grasp.tubes.locate.HoleResult list over its first `views` views) against the
    truth: per true tube seen in enough views, (present, error m, sigma m, squared Mahalanobis distance of the
    error under the top covariance); and the count of present empty holes."""
    needed = min(2, views)
    seen_by = {}
    for _, _, seen in scene.views[:views]:
        for hole in seen:
            seen_by[hole] = seen_by.get(hole, 0) + 1
    tubes, phantoms = [], 0
    for result in results:
        hole = (result.row, result.col)
        if hole in scene.empty:
            phantoms += result.present
        elif hole in scene.tops and seen_by.get(hole, 0) >= needed:
            if result.present:
                e = result.estimate
                error = e.top_m - scene.tops[hole]
                tubes.append((True, float(np.linalg.norm(error)), max(e.sigma_horizontal_m, e.sigma_vertical_m),
                              mahalanobis_squared(error, e.covariance[TOP, TOP])))
            else:
                tubes.append((False, np.nan, np.nan, np.nan))
    return {"tubes": tubes, "phantoms": phantoms, "empty_holes": len(scene.empty)}


def summary(scores: list[dict]) -> dict:
    """Recall, errors (mm), phantoms and the calibration over scored scenes: the median error per fused-sigma bin,
    the share of tops inside their 50 % and 90 % probability ellipsoids, and the sigma scale these tops fit."""
    tubes = [t for s in scores for t in s["tubes"]]
    present = np.array([t[0] for t in tubes], dtype=bool)
    errors = np.array([t[1] for t in tubes if t[0]])
    sigmas = np.array([t[2] for t in tubes if t[0]])
    distances_squared = [t[3] for t in tubes if t[0]]
    curve = []
    for low, high in zip(SIGMA_BINS_M[:-1], SIGMA_BINS_M[1:]):
        inside = (sigmas >= low) & (sigmas < high)
        curve.append({"sigma_mm": (1000 * low, 1000 * high), "tops": int(inside.sum()),
                      "median_mm": float(1000 * np.median(errors[inside])) if inside.any() else float("nan")})
    return {"tubes": len(tubes), "recall_pct": 100.0 * float(np.sum(errors <= FOUND_M) / max(len(tubes), 1)),
            "present_pct": 100.0 * float(present.mean()) if tubes else float("nan"),
            "median_mm": float(1000 * np.median(errors)) if errors.size else float("nan"),
            "p95_mm": float(1000 * np.percentile(errors, 95)) if errors.size else float("nan"),
            "phantoms": int(sum(s["phantoms"] for s in scores)),
            "empty_holes": int(sum(s["empty_holes"] for s in scores)), "curve": curve,
            "coverage_pct": coverage(distances_squared), "sigma_scale": fit_sigma_scale(distances_squared)}


def evaluate_views(folder, methods: dict, T_ee_cam, handeye_sigma, max_views: int, count: int | None = None,
                   seed: int = 0, progress=None, sigma_scales=None) -> dict:
    """{source: {K: summary}} over the scenes of a multi-view render folder for K = 1..max_views and each named
    method ({name: Method}); one hand-eye error per scene drawn from handeye_sigma ((m, rad), per axis).
    sigma_scales as in grasp.tubes.locate.locate_tubes ({} to fit them)."""
    folder = Path(folder)
    dataset = open_dataset(folder, "-tubes.yaml")
    rng = np.random.default_rng(seed)
    scores = {name: {k: [] for k in range(1, max_views + 1)} for name in methods}
    for scene_file in scene_files(folder)[:count]:
        scene = read_scene(folder, scene_file)
        delta = np.concatenate([rng.normal(0.0, handeye_sigma[0], 3), rng.normal(0.0, handeye_sigma[1], 3)])
        for name, method in methods.items():
            cues = scene_cues(dataset, scene, method, T_ee_cam, delta, handeye_sigma)
            for k in range(1, min(max_views, len(cues)) + 1):
                scores[name][k].append(score(scene, locate_tubes(cues[:k], scene.rack, sigma_scales=sigma_scales), k))
        if progress:
            progress(scene.name)
    return {name: {k: summary(s) for k, s in per_k.items()} for name, per_k in scores.items()}


def format_views_table(results: dict) -> str:
    """A Markdown table: source, K, tubes, recall within FOUND_M, present, median and p95 error, phantoms."""
    lines = ["| cues | views | tubes seen in >= 2 views | recall (<= 5 mm) | present | median | p95 | tops in "
             "empty holes |", "|---|---|---|---|---|---|---|---|"]
    for name, per_k in results.items():
        for k, s in per_k.items():
            lines.append(f"| {name} | {k} | {s['tubes']} | {s['recall_pct']:.1f} % | {s['present_pct']:.1f} % | "
                         f"{s['median_mm']:.2f} mm | {s['p95_mm']:.2f} mm | {s['phantoms']} of "
                         f"{s['empty_holes']} |")
    return "\n".join(lines)


def format_views_calibration(results: dict) -> str:
    """The calibration: per source and K, the median error (mm) of the tops in each fused-sigma bin, the
    ellipsoids' coverage and the sigma scale the tops fit."""
    lines = []
    for name, per_k in results.items():
        for k, s in per_k.items():
            cells = ", ".join(f"sigma {lo:.1f}-{hi:.1f} mm: {c['tops']} tops, median {c['median_mm']:.2f} mm"
                              for c in s["curve"] for lo, hi in [c["sigma_mm"]] if c["tops"])
            inside = ", ".join(f"{pct:.0f} % inside the {100 * p:.0f} % ellipsoid" for p, pct in
                               s["coverage_pct"].items())
            lines.append(f"- {name}, {k} views: {cells}; {inside} (fits sigma scale {s['sigma_scale']:.2f})")
    return "\n".join(lines)
