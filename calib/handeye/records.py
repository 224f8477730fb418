"""handeye.yaml and its PNG report, from a `HandEyeRun`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib import __version__
from calib.files import atomic_write_text, dump_yaml, utc_now_iso
from calib.handeye.report import write_handeye_report
from calib.transforms import nested_list, quaternion_xyzw

HANDEYE_FORMAT_VERSION = 1


def _pose_block(T) -> dict:
    return {"matrix": nested_list(T), "translation_m": [round(float(v), 9) for v in T[:3, 3]],
            "quaternion_xyzw": [round(float(v), 12) for v in quaternion_xyzw(T)]}


def handeye_mapping(run, camera_path, camera_poses_only=False) -> dict:
    """The content of handeye.yaml. X and Y keep their frame names (T_ee_cam, T_base_board for eye-in-hand)."""
    x_name, y_name = run.names.x, run.names.y
    closed_form = {}
    for method, entry in run.methods.items():
        if entry is None:
            closed_form[method] = {"failed": True}
            continue
        c = entry["consistency"]
        closed_form[method] = {
            x_name: nested_list(entry["X"]),
            "spread_translation_rms_mm": round(c["translation_rms_mm"], 4),
            "spread_rotation_rms_deg": round(c["rotation_rms_deg"], 5),
        }
    per_view = []
    for name in run.used:
        T_base_ee = run.robot_poses[name]
        entry = {"image": name}
        if name in run.per_view_rms_px:
            entry["rms_px"] = round(run.per_view_rms_px[name], 5)
        if name in run.pnp_rms_px:
            entry["pnp_rms_px"] = round(run.pnp_rms_px[name], 5)
        entry["T_base_cam"] = nested_list(T_base_ee @ run.X if run.setup == "eye-in-hand" else run.X)
        per_view.append(entry)
    return {
        "format_version": HANDEYE_FORMAT_VERSION,
        "created_at": utc_now_iso(),
        "software_version": __version__,
        "setup": run.setup,
        "method": ("Tsai-Lenz initial estimate, gtsam refinement of board-pose residuals (Huber)" if camera_poses_only
                   else "Tsai-Lenz initial estimate, gtsam reprojection refinement of every corner (Huber, "
                        f"pixel sigma {run.pixel_sigma_px:.3f} px"
                        f"{', per-view robot-pose corrections' if run.options.robot_pose_corrections else ''})"),
        x_name: nested_list(run.X),
        f"{x_name}_translation_m": [round(float(v), 9) for v in run.X[:3, 3]],
        f"{x_name}_quaternion_xyzw": [round(float(v), 12) for v in quaternion_xyzw(run.X)],
        y_name: nested_list(run.Y),
        "uncertainty_1sigma": {
            "translation_mm": [round(float(v) * 1000, 5) for v in run.sigma_translation_m],
            "rotation_deg": [round(float(np.degrees(v)), 6) for v in run.sigma_rotation_rad],
        },
        "closed_form": closed_form,
        "per_view": per_view,
        "excluded_views": run.excluded,
        "board_not_found": run.not_found,
        "half_turned_views": run.turned,
        "warnings": run.warnings,
        "board": run.board.describe() if run.board is not None else None,
        "intrinsics": {"file": str(Path(camera_path).name), "sha256": run.inputs["intrinsics"]} if camera_path else None,
        "inputs_sha256": run.inputs,
    }


def report_path_for(handeye_path) -> Path:
    """handeye.yaml -> handeye_report.png beside it."""
    handeye_path = Path(handeye_path)
    return handeye_path.with_name(handeye_path.stem + "_report.png")


def write_handeye_outputs(run, out_path, camera_path, camera_poses_only=False) -> tuple[Path, Path]:
    """Write the report and handeye.yaml atomically; returns both paths."""
    mapping = handeye_mapping(run, camera_path, camera_poses_only)
    report = report_path_for(out_path)
    write_handeye_report(report, run)
    atomic_write_text(out_path, dump_yaml(mapping))
    return Path(out_path), report
