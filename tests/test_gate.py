"""The grasp gate: every refusal reason, and `calib status`."""

from __future__ import annotations

import datetime as dt

import pytest
import yaml

from calib.validation.gate import GateRefused, require_verified
from calib.validation.pipeline import run_verification
from conftest import SAMPLE_BOARDS, assert_clean_input_error, run_cli

VALIDATION = SAMPLE_BOARDS / "validation"


def _verify(cell, subset="ok"):
    folder = VALIDATION / subset
    return run_verification("validate", cell[0], cell[1], folder / "poses.yaml", folder / "images")


def _refusal(cell, **kwargs) -> GateRefused:
    with pytest.raises(GateRefused) as caught:
        require_verified(cell[0], cell[1], **kwargs)
    return caught.value


def test_verified_chain_is_returned(cell_copy):
    run = _verify(cell_copy)
    chain = require_verified(*cell_copy)
    assert chain.record["record_sha256"] == run.record["record_sha256"]
    assert (chain.expires_at - chain.verified_at).total_seconds() == pytest.approx(12 * 3600)
    assert chain.handeye.X.shape == (4, 4) and chain.camera.camera_matrix.shape == (3, 3)


def test_no_record(cell_copy):
    refusal = _refusal(cell_copy)
    assert refusal.code == "no_record" and "calib validate" in str(refusal)


def test_failed_record(cell_copy):
    _verify(cell_copy, "drifted/camera_bump")
    refusal = _refusal(cell_copy)
    assert refusal.code == "failed" and "camera moved" in str(refusal)


def test_record_for_other_files(cell_copy):
    _verify(cell_copy)
    data = yaml.safe_load(cell_copy[1].read_text())
    data["created_at"] = "2026-12-13T00:00:00Z"  # the hand-eye file was rewritten after the check
    cell_copy[1].write_text(yaml.safe_dump(data, sort_keys=False))
    refusal = _refusal(cell_copy)
    assert refusal.code == "other_files" and "handeye" in str(refusal)


def test_expired_record_and_configurable_shift(cell_copy):
    _verify(cell_copy)
    later = dt.datetime.now(dt.timezone.utc) + dt.timedelta(hours=13)
    refusal = _refusal(cell_copy, now=later)
    assert refusal.code == "expired" and "older than the shift (12 h)" in str(refusal)
    assert require_verified(*cell_copy, max_age_s=14 * 3600, now=later).record["verdict"] == "pass"
    assert _refusal(cell_copy, max_age_s=600, now=dt.datetime.now(dt.timezone.utc) + dt.timedelta(hours=1)).code \
        == "expired"


def test_edited_record(cell_copy):
    run = _verify(cell_copy, "drifted/camera_bump")
    record = yaml.safe_load(run.record_path.read_text())
    record["verdict"] = "pass"
    run.record_path.write_text(yaml.safe_dump(record, sort_keys=False))
    assert _refusal(cell_copy).code == "edited"


def test_malformed_record(cell_copy):
    record_path = cell_copy[1].with_name("verification.yaml")
    record_path.write_text("verdict: [pass\n")
    assert _refusal(cell_copy).code == "malformed"
    record_path.write_text("verdict: pass\n")
    assert _refusal(cell_copy).code == "malformed"


def _status(cell):
    return run_cli("status", "--intrinsics", cell[0], "--handeye", cell[1])


def test_status_verified_and_expiry(cell_copy):
    _verify(cell_copy)
    proc = _status(cell_copy)
    assert proc.returncode == 0
    assert "state:      verified at" in proc.stdout and "expires" in proc.stdout
    assert cell_copy[1].name in proc.stdout and cell_copy[0].name in proc.stdout


def test_status_not_verified(cell_copy):
    proc = _status(cell_copy)
    assert proc.returncode == 1 and "NOT VERIFIED (no_record)" in proc.stdout


def test_status_edited_record_is_bad_input(cell_copy):
    run = _verify(cell_copy)
    record = yaml.safe_load(run.record_path.read_text())
    record["results"]["max_mm"] = 0.01
    run.record_path.write_text(yaml.safe_dump(record, sort_keys=False))
    assert_clean_input_error(_status(cell_copy), "verification.yaml", "was edited")
