"""Evaluation of the completion methods on a ClearGrasp-layout data set, in the form of the paper's Tables 1/2.

Methods: the raw sensor depth; FDC alone; ClearGrasp's formulation (global optimisation without FDC, each tangent
residual with its pixel's own normal) with oracle cues; ours (FDC + global optimisation with midpoint normals) with
oracle, geometric and learned cues, and with ClearGrasp's pixel normals; and the ablations of ours without one FDC step
(Ours-I: no inversion, Ours-Shc: no small-hole closure, Ours-Shf: no small-hole fill, Ours-Lhf: no large-hole
fill), with oracle cues so that only the FDC step changes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from grasp.depth.cues import CuesProvider, GeometricCues, OracleCues
from grasp.depth.learned_cues import LearnedCues
from grasp.depth.dataset import load_frame, open_dataset
from grasp.depth.fdc import ABLATIONS
from grasp.depth.frames import RgbdFrame
from grasp.depth.method_names import METHOD_NAMES
from grasp.depth.metrics import image_metrics, mean_metrics
from grasp.depth.pipeline import CompletionOptions, complete, prepare_depth


@dataclass(frozen=True)
class Method:
    """A row of the table: its name, the label printed, and how it completes a frame (cues=None: none needed)."""

    name: str
    label: str
    cues: CuesProvider | None
    options: CompletionOptions | None  # None: no global optimisation, only prepare_depth with FDC (or raw)

    def run(self, frame: RgbdFrame, cues_cache: dict) -> np.ndarray:
        """The completed depth of a frame (metres)."""
        if self.cues is None:
            return prepare_depth(frame.raw_depth, self.options) if self.options else frame.raw_depth
        if self.cues.name not in cues_cache:
            cues_cache[self.cues.name] = self.cues.cues_for(frame)
        return complete(frame.rgb, frame.raw_depth, frame.intrinsics, cues_cache[self.cues.name], self.options)


def build_methods(base: CompletionOptions = CompletionOptions(), learned_model=None) -> dict[str, Method]:
    """All methods of the table, keyed by their command-line names, in table order; learned_model (.onnx)
    overrides the shipped cue model."""
    oracle, geometric = OracleCues(), GeometricCues()
    methods = [
        Method("raw", "Raw sensor depth", None, None),
        Method("fdc", "FDC", None, base),
        Method("cleargrasp-oracle", "ClearGrasp formulation (oracle cues)", oracle,
               replace(base, fdc=None, midpoint_normals=False)),
        Method("ours-oracle", "Ours (oracle cues)", oracle, base),
        Method("ours-oracle-pixelnormal", "Ours, pixel normals (oracle cues)", oracle,
               replace(base, midpoint_normals=False)),
        Method("ours-geometric", "Ours (geometric cues)", geometric, base),
        Method("ours-learned", "Ours (learned cues)",
               LearnedCues(learned_model) if learned_model else LearnedCues(), base),
    ]
    for short in ABLATIONS:
        methods.append(Method(f"ours-{short}", f"Ours-{short} (oracle cues)", oracle,
                              replace(base, fdc=base.fdc.without(short))))
    return {method.name: method for method in methods}


def evaluate(folder, names=METHOD_NAMES, base: CompletionOptions = CompletionOptions(),
             progress: Callable[[str], None] | None = None, learned_model=None) -> dict[str, dict]:
    """Score the named methods on every frame of a data set: {method: {rmse, rel, mae, delta105, delta110,
    delta125, images}} (metres and %); learned_model overrides the shipped cue model."""
    dataset = open_dataset(folder)
    methods = build_methods(base, learned_model)
    scores = {name: [] for name in names}
    for files in dataset.frames:
        frame = load_frame(dataset, files)
        cache: dict = {}
        for name in names:
            metrics = image_metrics(methods[name].run(frame, cache), frame.truth.depth, frame.truth.mask)
            if metrics is not None:
                scores[name].append(metrics)
        if progress:
            progress(frame.name)
    return {name: mean_metrics(values) for name, values in scores.items()}


def format_table(results: dict[str, dict]) -> str:
    """The results as a text table like the paper's Tables 1 and 2 (RMSE, REL, MAE in m; deltas in %)."""
    methods = build_methods()
    lines = [f"{'method':40}{'RMSE':>8}{'REL':>8}{'MAE':>8}{'d1.05':>8}{'d1.10':>8}{'d1.25':>8}{'images':>8}"]
    for name, m in results.items():
        lines.append(f"{methods[name].label:40}{m['rmse']:8.3f}{m['rel']:8.3f}{m['mae']:8.3f}{m['delta105']:8.2f}"
                     f"{m['delta110']:8.2f}{m['delta125']:8.2f}{m['images']:8d}")
    return "\n".join(lines)


def method_depth_sources(names, methods=None, with_cues: bool = False) -> dict:
    """{name: frame -> completed depth (m)} for the named methods, or with_cues {name: frame -> (depth, the cues
    it was completed with or None)}; consecutive calls on the same frame share its cues, so each cue is computed
    once per frame whatever the number of methods."""
    methods = methods or build_methods()
    state = {"frame": None, "cues": {}}

    def source(name):
        def run(frame):
            if state["frame"] != frame.name:
                state["frame"], state["cues"] = frame.name, {}
            depth = methods[name].run(frame, state["cues"])
            if not with_cues:
                return depth
            cues = methods[name].cues
            return depth, state["cues"].get(cues.name) if cues is not None else None
        return run

    return {name: source(name) for name in names}
