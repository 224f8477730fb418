"""Verification on the simulated cell's fresh views: the ok set passes, each drifted set fails with its diagnosis."""

from __future__ import annotations

import json

import pytest
import yaml

from conftest import SAMPLE_BOARDS, run_cli

VALIDATION = SAMPLE_BOARDS / "validation"


def _check(command, cell, subset, *extra):
    camera, handeye = cell
    folder = VALIDATION / subset
    return run_cli(command, "--intrinsics", camera, "--handeye", handeye, "--poses", folder / "poses.yaml",
                   "--images", folder / "images", *extra)


def test_ok_set_passes_and_records(cell_copy):
    proc = _check("validate", cell_copy, "ok")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "validate PASS" in proc.stdout
    record_path = cell_copy[1].with_name("verification.yaml")
    record = yaml.safe_load(record_path.read_text())
    assert record["verdict"] == "pass" and record["kind"] == "validate"
    assert record["results"]["worst_view_excess_mm"] < record["thresholds"]["view_excess_mm"]
    assert record["results"]["excess_rms_mm"] < record["thresholds"]["excess_rms_mm"]
    assert record["files"]["handeye"]["sha256"] and record["files"]["intrinsics"]["sha256"]
    assert record["host"] and record["created_at"].endswith("Z") and len(record["results"]["per_view"]) == 8
    assert record["thresholds"]["view_excess_mm"] == pytest.approx(1.0)


def test_log_is_only_appended(cell_copy):
    log = cell_copy[1].with_name("verification_log.jsonl")
    assert _check("validate", cell_copy, "ok").returncode == 0
    first = log.read_text()
    assert _check("drift", cell_copy, "drifted/camera_bump").returncode == 1
    text = log.read_text()
    assert text.startswith(first)
    entries = [json.loads(line) for line in text.splitlines()]
    assert [e["verdict"] for e in entries] == ["pass", "fail"]


def test_camera_bump_is_diagnosed(cell_copy):
    proc = _check("drift", cell_copy, "drifted/camera_bump", "--json")
    assert proc.returncode == 1
    record = json.loads(proc.stdout)
    assert record["diagnosis"].startswith("camera moved") and "recalibrate hand-eye" in record["diagnosis"]
    moved = record["results"]["camera_on_flange"]
    truth = yaml.safe_load((VALIDATION / "drifted" / "camera_bump" / "ground_truth.yaml").read_text())
    assert "2 mm and 0.5 deg" in truth["note"]
    assert moved["translation_mm"] == pytest.approx(2.0, abs=0.4)
    assert moved["rotation_deg"] == pytest.approx(0.5, abs=0.1)


def test_focus_change_is_diagnosed(cell_copy):
    proc = _check("drift", cell_copy, "drifted/focus")
    assert proc.returncode == 1
    assert "drift FAIL: intrinsics changed: focal length +" in proc.stdout
    assert "recalibrate intrinsics" in proc.stdout


def test_drift_on_ok_views_passes(cell_copy):
    proc = _check("drift", cell_copy, "ok", "--json")
    assert proc.returncode == 0
    record = json.loads(proc.stdout)
    assert record["kind"] == "drift" and record["verdict"] == "pass"
    assert record["results"]["camera_on_flange"]["translation_mm"] < 0.5


def test_images_of_another_resolution(cell_copy, tmp_path):
    import cv2

    images = tmp_path / "big"
    images.mkdir()
    for path in sorted((VALIDATION / "ok" / "images").iterdir()):
        cv2.imwrite(str(images / path.name), cv2.resize(cv2.imread(str(path)), (1280, 960)))
    camera, handeye = cell_copy
    proc = run_cli("validate", "--intrinsics", camera, "--handeye", handeye, "--poses",
                   VALIDATION / "ok" / "poses.yaml", "--images", images)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert ("camera.yaml:" in proc.stderr or "camera.refined.yaml:" in proc.stderr) and "1280x960" in proc.stderr
    assert not handeye.with_name("verification.yaml").exists()


def test_poses_without_images(cell_copy, tmp_path):
    camera, handeye = cell_copy
    images = tmp_path / "few"
    images.mkdir()
    for path in sorted((VALIDATION / "ok" / "images").iterdir())[:5]:
        (images / path.name).write_bytes(path.read_bytes())
    proc = run_cli("validate", "--intrinsics", camera, "--handeye", handeye, "--poses",
                   VALIDATION / "ok" / "poses.yaml", "--images", images)
    assert proc.returncode == 2 and "pose(s) without image" in proc.stderr and "check_07.png" in proc.stderr


@pytest.mark.parametrize("which, text", [("camera", "image_width: [\n"), ("handeye", "setup: eye-in-hand\n"),
                                         ("handeye", "}{ not yaml")])
def test_garbled_calibration_file(cell_copy, which, text):
    camera, handeye = cell_copy
    (camera if which == "camera" else handeye).write_text(text)
    proc = _check("validate", cell_copy, "ok")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert ("camera.yaml" if which == "camera" else "handeye.yaml") in proc.stderr


def test_missing_calibration_file(cell_copy):
    cell_copy[1].unlink()
    proc = _check("validate", cell_copy, "ok")
    assert proc.returncode == 2 and "handeye.yaml: hand-eye file not found" in proc.stderr


def test_mismatched_intrinsics_and_handeye(cell_copy):
    camera, _ = cell_copy
    data = yaml.safe_load(camera.read_text())
    data["camera_name"] = "another"
    camera.write_text(yaml.safe_dump(data))
    proc = _check("validate", cell_copy, "ok")
    assert proc.returncode == 2 and "another intrinsics file" in proc.stderr
