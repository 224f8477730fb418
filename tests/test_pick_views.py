"""`grasp pick --views`: the pick looks at its target again from candidate poses around the source rack and fuses
its top over the views (grasp.pick.more_views), in the simulated cell over the real protocols."""

from __future__ import annotations

import numpy as np
import pytest

from calib.validation.pipeline import run_verification
from conftest import SAMPLE_BOARDS, assert_clean_input_error, run_cli
from grasp.pick.record import read_records
from sim.cell.launch import start_cell_process

HOST = "127.0.0.151"


@pytest.fixture(scope="module")
def cell():
    with start_cell_process(HOST, seed=0) as process:
        yield process.host


@pytest.fixture()
def verified(cell_copy):
    camera, handeye = cell_copy
    run = run_verification("validate", camera, handeye, SAMPLE_BOARDS / "validation" / "ok" / "poses.yaml",
                           SAMPLE_BOARDS / "validation" / "ok" / "images")
    assert run.result.passed
    return camera, handeye


def test_more_views_fuse_the_targets_top_and_the_pick_places_it(cell, verified, tmp_path):
    camera, handeye = verified
    proc = run_cli("pick", "--robot", HOST, "--gripper", HOST, "--camera", f"sim:{HOST}", "--intrinsics", camera,
                   "--handeye", handeye, "--log", tmp_path / "picks.jsonl", "--png-dir", tmp_path / "png",
                   "--method", "oracle", "--views", "3", script="grasp", timeout=400)
    record = read_records(tmp_path / "picks.jsonl")[-1]
    assert proc.returncode == 0 and record["ok"], (proc.stdout[-2000:], proc.stderr[-2000:])
    looks = record["looks"][0]
    print("\nviews:", [v["name"] for v in looks["views"]], "skipped:", looks["skipped"])
    for fused in looks["fused"]:
        print(fused)
    assert 2 <= len(looks["views"]) <= 3
    assert len(looks["fused"]) == len(looks["views"])
    last = looks["fused"][-1]
    assert last["present"]
    assert last["sigma_horizontal_m"] < 0.002 and last["sigma_vertical_m"] < 0.003
    attempt = record["attempts"][-1]
    assert np.allclose(attempt["tube"]["top_base_m"], last["top_base_m"], atol=1e-5)  # the fused top was picked
    assert attempt["true_tube"]["top_error_m"] < 0.003
    assert "more_views" in attempt["timings_s"]


@pytest.mark.parametrize("value", ["0", "-2", "many"])
def test_a_bad_view_count_is_one_line_exit_2(tmp_path, value):
    camera = tmp_path / "camera.yaml"
    proc = run_cli("pick", "--robot", HOST, "--gripper", HOST, "--camera", f"sim:{HOST}", "--intrinsics", camera,
                   "--handeye", camera, "--views", value, script="grasp")
    assert_clean_input_error(proc, "--views")
