"""The embedded sample sets are exactly what their generators make from the recorded seeds (images byte for byte,
the ground truth's numbers to their last few bits)."""

from __future__ import annotations

import filecmp

import pytest
import yaml

from conftest import SAMPLE_BOARDS
from sim.handeye_cell import generate_charuco_cell_samples, generate_handeye_samples, generate_noisy_handeye_samples
from sim.sample_intrinsics import ID_BOARD_SETS, generate_id_board_samples
from sim.validation_sets import generate_validation_sets


# Floats in the ground truth (joint angles from IK, poses) may differ in their last bits on another CPU (numpy's
# and OpenBLAS's kernels are chosen at run time, docs/sim-cell.md): equal to this relative tolerance is the same.
FLOAT_RTOL, FLOAT_ATOL = 1e-9, 1e-12


def _differences(a, b, where: str = "") -> list[str]:
    """Where two loaded YAML documents differ: numbers beyond FLOAT_RTOL / FLOAT_ATOL, anything else unequal."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{where}: keys {sorted(a)} != {sorted(b)}"]
        return [d for key in a for d in _differences(a[key], b[key], f"{where}.{key}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} items != {len(b)}"]
        return [d for k, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{where}[{k}]")]
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool) and not isinstance(b, bool):
        return [] if abs(a - b) <= FLOAT_ATOL + FLOAT_RTOL * abs(b) else [f"{where}: {a!r} != {b!r}"]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"]


def _same_file(generated, committed) -> bool:
    """A YAML file holds the same values (numbers to FLOAT_RTOL); any other file is the same byte for byte."""
    if generated.suffix == ".yaml":
        found = _differences(yaml.safe_load(generated.read_text()), yaml.safe_load(committed.read_text()))
        return not found
    return filecmp.cmp(generated, committed, shallow=False)


def _same_tree(generated, committed):
    names = sorted(p.relative_to(committed) for p in committed.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(generated) for p in generated.rglob("*") if p.is_file())
    mismatched = [str(n) for n in names if not _same_file(generated / n, committed / n)]
    assert mismatched == []


def test_handeye_set_regenerates_identically(tmp_path):
    committed = SAMPLE_BOARDS / "handeye"
    seed = yaml.safe_load((committed / "ground_truth.yaml").read_text())["seed"]
    generate_handeye_samples(tmp_path / "handeye", seed=seed)
    _same_tree(tmp_path / "handeye", committed)


def test_noisy_handeye_set_regenerates_identically(tmp_path):
    committed = SAMPLE_BOARDS / "handeye_noisy"
    seed = yaml.safe_load((committed / "ground_truth.yaml").read_text())["seed"]
    generate_noisy_handeye_samples(tmp_path / "handeye_noisy", seed=seed)
    _same_tree(tmp_path / "handeye_noisy", committed)


def test_validation_sets_regenerate_identically(tmp_path):
    committed = SAMPLE_BOARDS / "validation"
    seed = yaml.safe_load((committed / "ok" / "ground_truth.yaml").read_text())["seed"]
    generate_validation_sets(tmp_path / "validation", seed=seed)
    _same_tree(tmp_path / "validation", committed)



def _same_subset(generated, committed, names):
    """The generated files (the ground truth and the rendered `names`) equal the committed ones (_same_file)."""
    assert sorted(p.name for p in generated.rglob("*") if p.is_file() and p.suffix == ".png") == sorted(names)
    for path in [p for p in generated.rglob("*") if p.is_file()]:
        assert _same_file(path, committed / path.relative_to(generated)), path.name


# Rendering a whole id-board set takes minutes on a loaded machine: these check the complete ground truth and a
# few views (the first, partial ones and the last), which the per-view render seeds make identical to a full run.
SUBSET = (0, 2, 13, 29)


@pytest.mark.parametrize("folder", [entry[0] for entry in ID_BOARD_SETS])
def test_id_board_sets_regenerate_identically(tmp_path, folder):
    committed = SAMPLE_BOARDS / folder
    truth = yaml.safe_load((committed / "ground_truth.yaml").read_text())
    offset = {entry[0]: entry[2] for entry in ID_BOARD_SETS}[folder]
    generate_id_board_samples(tmp_path, seed=truth["seed"] - offset, only=folder, render_views=SUBSET)
    assert len(truth["views"]) == len(list(committed.glob("*.png"))) > max(SUBSET)
    _same_subset(tmp_path / folder, committed, [f"view_{i:02d}.png" for i in SUBSET])


def test_charuco_cell_regenerates_identically(tmp_path):
    committed = SAMPLE_BOARDS / "handeye_charuco"
    seed = yaml.safe_load((committed / "ground_truth.yaml").read_text())["seed"]
    generate_charuco_cell_samples(tmp_path, seed=seed, render_views=(0, 17))
    _same_subset(tmp_path, committed, ["view_00.png", "view_17.png"])
