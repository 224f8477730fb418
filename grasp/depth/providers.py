"""Choosing the cue provider by name: `learned` (the shipped cue network), `geometric`, `oracle` (a data set's
ground truth), or `auto`: learned when the shipped model is present, else geometric."""

from __future__ import annotations

from calib.errors import InputError
from grasp.depth.cues import CuesProvider, GeometricCues, OracleCues
from grasp.depth.fdc import FdcOptions
from grasp.depth.learned_cues import LearnedCues, auto_cues_name

CUE_NAMES = ("auto", "learned", "geometric", "oracle")


def cues_provider(name: str = "auto", fdc: FdcOptions | None = None, model_path=None) -> CuesProvider:
    """The provider called `name` (see the module docstring); model_path overrides the shipped model."""
    if name == "auto":
        name = "learned" if model_path is not None else auto_cues_name()
    if name == "learned":
        return LearnedCues(model_path) if model_path is not None else LearnedCues()
    if name == "geometric":
        return GeometricCues(fdc=fdc or FdcOptions())
    if name == "oracle":
        return OracleCues()
    raise InputError(f"unknown cues {name!r}: use one of {', '.join(CUE_NAMES)}")
