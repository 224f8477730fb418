"""Turning an `IntrinsicsRun` into its records: camera.yaml, the JSON summary, and the report beside them."""

from __future__ import annotations

from pathlib import Path

from calib import __version__
from calib.camera_file import CAMERA_FILE_FORMAT_VERSION, camera_info_mapping
from calib.files import dump_yaml, utc_now_iso, write_file_set
from calib.intrinsics import zhang
from calib.intrinsics.information import views_information
from calib.intrinsics.worst_view import explain_worst_view


def camera_file_mapping(run, camera_name="camera") -> dict:
    """The full camera.yaml content: ROS camera_info keys, then our `calibration` block."""
    result = run.result
    worst = explain_worst_view(result)
    data = camera_info_mapping(
        result.camera_matrix, result.dist_coeffs, result.image_size_px, result.options.ros_model, camera_name
    )
    data["calibration"] = {
        "format_version": CAMERA_FILE_FORMAT_VERSION,
        "created_at": utc_now_iso(),
        "software_version": __version__,
        "method": "zhang (OpenCV calibrateCameraExtended)",
        "model_options": {
            "distortion": result.options.distortion,
            "fix_aspect": result.options.fix_aspect,
            "zero_tangential": result.options.zero_tangential,
            "fix_k3": result.options.fix_k3,
        },
        "rms_px": result.rms_px,
        "std_devs": result.std_devs,
        "information": views_information(result),
        "views_used": len(result.used),
        "per_view_rms_px": {f.view.name: round(f.rms_px, 5) for f in result.used},
        "rejected_views": [{"name": f.view.name, "rms_px": round(f.rms_px, 5)} for f in result.rejected],
        "outlier_rule": {"ratio_to_median": zhang.OUTLIER_RATIO, "floor_px": zhang.OUTLIER_FLOOR_PX},
        "board_not_found": list(run.not_found),
        "grids_refused": ({o.name: o.refused for o in run.detection.refused} if run.detection else {}),
        "verdict": run.verdict.as_dict() if run.verdict else None,
        "model_choice": run.model_choice.as_dict() if run.model_choice else None,
        "projection_uncertainty_px": uncertainty_record(run),
        "cross_validation_px": run.cross_validation.summary() if run.cross_validation else None,
        "worst_view": worst["explanation"] if worst else None,
        "weak_data": [f.as_dict() for f in run.findings],
        "board": run.board.describe() if run.board is not None else None,
        "inputs_sha256": run.inputs,
    }
    return data


def uncertainty_record(run) -> dict | None:
    """The projection uncertainty (1-sigma, px) at the working distance: centre, corners, median, max."""
    if run.uncertainty is None:
        return None
    return {"working_distance_m": round(run.working_distance_m, 4), **run.uncertainty.summary()}


def summary(run) -> dict:
    """The machine-readable summary printed by `--json`."""
    result = run.result
    K = result.camera_matrix
    return {
        "fx": float(K[0, 0]),
        "fy": float(K[1, 1]),
        "cx": float(K[0, 2]),
        "cy": float(K[1, 2]),
        "dist": [float(v) for v in result.dist_coeffs],
        "rms_px": result.rms_px,
        "views_used": len(result.used),
        "views_rejected": [{"name": f.view.name, "rms_px": f.rms_px} for f in result.rejected],
    }


def report_path_for(camera_path) -> Path:
    """The report PNG that belongs beside a camera file: camera.yaml -> camera_report.png."""
    camera_path = Path(camera_path)
    return camera_path.with_name(camera_path.stem + "_report.png")


def write_intrinsics_outputs(run, camera_path, camera_name="camera", with_report=True) -> tuple[Path | None, Path | None]:
    """Write the report and camera.yaml as one set (both appear together or neither); returns both paths.

    A fit that fails its verdict gets the report only (the camera path returned is None): a model known to be
    wrong is never written where the next step would read it. `with_report=False` skips the PNG; the report path
    returned is then None.
    """
    camera_path = Path(camera_path)
    mapping = camera_file_mapping(run, camera_name)
    report = report_path_for(camera_path)
    passed = run.verdict is None or run.verdict.passed
    title = f"{camera_path.name}: RMS {run.result.rms_px:.3f} px" + ("" if passed else " - FIT FAILED, not written")
    files = {}
    if with_report or not passed:
        from calib.intrinsics.report import intrinsics_report_png  # here: --no-report never loads the drawing code

        files[report] = intrinsics_report_png(run, mapping["calibration"]["worst_view"] or "", title)
    if passed:
        files[camera_path] = dump_yaml(mapping).encode("utf-8")
    write_file_set(files)
    return (camera_path if passed else None), (report if report in files else None)
