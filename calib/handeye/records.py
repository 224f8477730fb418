"""handeye.yaml and its PNG report, from a `HandEyeRun`."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from calib import __version__
from calib.files import dump_yaml, utc_now_iso, write_file_set
from calib.handeye.joint_intrinsics import refined_camera_mapping, refined_camera_path
from calib.handeye.report import handeye_report_png
from calib.handeye.ros_publish import DEFAULT_CHILD_FRAME, DEFAULT_PARENT_FRAMES
from calib.transforms import nested_list, quaternion_xyzw

HANDEYE_FORMAT_VERSION = 1


def _pose_block(T) -> dict:
    return {"matrix": nested_list(T), "translation_m": [round(float(v), 9) for v in T[:3, 3]],
            "quaternion_xyzw": [round(float(v), 12) for v in quaternion_xyzw(T)]}


def _method_text(run, camera_poses_only) -> str:
    if camera_poses_only:
        return ("Tsai-Lenz initial estimate, gtsam refinement of board-pose residuals (noise estimated by "
                "variance components, Huber at its 99 % quantile)")
    corrections = ", per-view robot-pose corrections" if run.options.robot_pose_corrections else ""
    return ("Tsai-Lenz initial estimate, gtsam reprojection refinement of every corner (pixel sigma "
            f"{run.pixel_sigma_px:.3f} px{corrections}; noise estimated by variance components unless given, "
            "Huber at its 99 % quantile)")


def _noise_block(run) -> dict:
    """The sigmas the refinement used, which it estimated, and each group's chi2 over its redundancy."""
    noise = run.refinement.noise
    block = {"sigmas": {k: round(float(v), 9) for k, v in noise["sigmas"].items()},
             "estimated": list(noise["estimated"]),
             "chi2_per_redundancy": {str(k): round(noise["chi2"][k] / max(noise["redundancy"][k], 1e-9), 4)
                                     for k in noise["chi2"]},
             "variance_factor": round(float(noise["variance_factor"]), 5)}
    if run.robot_noise is not None:
        block["robot_pose_error"] = {k: (round(v, 5) if isinstance(v, float) else v)
                                     for k, v in run.robot_noise.items()}
    return block


def _leave_one_out_block(table) -> dict:
    """Held-out prediction per method, rounded for the file (per-view rows included), and the leave-one-out
    (jackknife) 1-sigma of X per axis (mm, deg), to set beside `uncertainty_1sigma`."""
    def rounded(value, digits):
        return None if value is None else round(value, digits)

    return {name: {"reprojection_rms_px": rounded(row["reprojection_rms_px"], 4),
                   "translation_rms_mm": round(row["translation_rms_mm"], 4),
                   "rotation_rms_deg": round(row["rotation_rms_deg"], 5),
                   "jackknife_1sigma": {
                       "translation_mm": [round(float(v) * 1000, 5) for v in row["jackknife_sigma_translation_m"]],
                       "rotation_deg": [round(float(np.degrees(v)), 6) for v in row["jackknife_sigma_rotation_rad"]]},
                   "per_view": [{"px": rounded(v["px"], 4), "mm": round(v["mm"], 4), "deg": round(v["deg"], 5)}
                                for v in row["per_view"]]}
            for name, row in table.items()}


def handeye_mapping(run, camera_path, camera_poses_only=False, frames=None) -> dict:
    """The content of handeye.yaml. X and Y keep their frame names (T_ee_cam, T_base_board for eye-in-hand);
    `frames` (parent, child) names X's frames for ROS (default: tool0 or base, camera_color_optical_frame)."""
    parent, child = frames or (DEFAULT_PARENT_FRAMES[run.setup], DEFAULT_CHILD_FRAME)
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
            entry["corrected_rms_px"] = round(run.per_view_corrected_rms_px[name], 5)
        if name in run.pnp_rms_px:
            entry["pnp_rms_px"] = round(run.pnp_rms_px[name], 5)
        entry["T_base_cam"] = nested_list(T_base_ee @ run.X if run.setup == "eye-in-hand" else run.X)
        per_view.append(entry)
    return {
        "format_version": HANDEYE_FORMAT_VERSION,
        "created_at": utc_now_iso(),
        "software_version": __version__,
        "setup": run.setup,
        "method": _method_text(run, camera_poses_only),
        x_name: nested_list(run.X),
        "frames": {"parent": parent, "child": child},
        f"{x_name}_translation_m": [round(float(v), 9) for v in run.X[:3, 3]],
        f"{x_name}_quaternion_xyzw": [round(float(v), 12) for v in quaternion_xyzw(run.X)],
        y_name: nested_list(run.Y),
        "uncertainty_1sigma": {
            "translation_mm": [round(float(v) * 1000, 5) for v in run.sigma_translation_m],
            "rotation_deg": [round(float(np.degrees(v)), 6) for v in run.sigma_rotation_rad],
        },
        "noise": _noise_block(run),
        "closed_form": closed_form,
        "leave_one_out": _leave_one_out_block(run.leave_one_out),
        "per_view": per_view,
        "excluded_views": run.excluded,
        "board_not_found": run.not_found,
        "half_turned_views": run.turned,
        "flipped_tag_poses": run.flipped,
        "warnings": run.warnings,
        "input_checks": [verdict.as_record() for verdict in run.input_checks],
        "board": run.board.describe() if run.board is not None else None,
        "intrinsics": {"file": str(Path(camera_path).name), "sha256": run.inputs["intrinsics"]} if camera_path else None,
        "intrinsics_refinement": run.intrinsics_decision.as_record() if run.intrinsics_decision else None,
        "inputs_sha256": run.inputs,
    }


def report_path_for(handeye_path) -> Path:
    """handeye.yaml -> handeye_report.png beside it."""
    handeye_path = Path(handeye_path)
    return handeye_path.with_name(handeye_path.stem + "_report.png")


def write_handeye_outputs(run, out_path, camera_path, camera_poses_only=False, frames=None,
                          with_report=True) -> tuple[Path, Path | None]:
    """Write the report, handeye.yaml and, when the intrinsics were refined with the chain, the refined camera file
    (`calib.handeye.joint_intrinsics.refined_camera_path`, named with its hash in handeye.yaml) as one set (all
    appear together or none); returns the first two paths. `with_report=False` skips the report (its path returned
    is then None). The original camera file is never touched."""
    mapping = handeye_mapping(run, camera_path, camera_poses_only, frames)
    files = {}
    if run.intrinsics_decision is not None and run.intrinsics_decision.refined:
        refined = dump_yaml(refined_camera_mapping(run)).encode("utf-8")
        path = refined_camera_path(out_path, camera_path)
        files[path] = refined
        mapping["intrinsics_refinement"]["refined_camera_file"] = {"file": path.name,
                                                                   "sha256": hashlib.sha256(refined).hexdigest()}
    files[Path(out_path)] = dump_yaml(mapping).encode("utf-8")
    report = report_path_for(out_path) if with_report else None
    if report is not None:
        files[report] = handeye_report_png(run)
    write_file_set(files)
    return Path(out_path), report
