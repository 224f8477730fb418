"""A motion plan as JSON-ready data and as readable lines, and a PNG of its joint profiles."""

from __future__ import annotations

import io

import numpy as np

from calib.errors import InputError
from calib.files import atomic_write_bytes
from grasp.motion.planner import MotionPlan
from grasp.motion.timing import MotionLimits

JOINTS = ("q1", "q2", "q3", "q4", "q5", "q6")


def _rounded(values, digits=9):
    """Nested float lists rounded to `digits` decimals, for JSON."""
    return np.round(np.asarray(values, dtype=np.float64), digits).tolist()


def plan_mapping(plan: MotionPlan, limits: MotionLimits) -> dict:
    """ok, reason, duration_s, clearances (m), q_final, waypoints, rate_hz and samples [[t, q1..q6], ...]."""
    mapping = {"ok": plan.ok, "reason": plan.reason, "duration_s": round(plan.duration_s, 6),
               "clearance_m": plan.clearance_m,
               "min_clearance_m": round(plan.min_clearance_m, 6) if plan.ok else None,
               "closest_pair": list(plan.closest_pair),
               "q_final": _rounded(plan.q_goal) if plan.ok else None,
               "waypoints": _rounded(plan.waypoints) if plan.ok else [], "rate_hz": limits.rate_hz}
    if plan.ok:
        velocity_ratio, acceleration_ratio = plan.trajectory.peak_ratios(limits)
        mapping.update(peak_velocity_ratio=round(velocity_ratio, 6),
                       peak_acceleration_ratio=round(acceleration_ratio, 6))
    mapping["stats"] = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in plan.stats.items()}
    mapping["samples"] = _rounded(plan.trajectory.samples(limits.rate_hz)) if plan.ok else []
    return mapping


def plan_lines(plan: MotionPlan, limits: MotionLimits) -> list[str]:
    """A human-readable summary of the plan."""
    if not plan.ok:
        return [f"no plan: {plan.reason}"]
    velocity_ratio, acceleration_ratio = plan.trajectory.peak_ratios(limits)
    samples = plan.trajectory.samples(limits.rate_hz)
    lines = [f"plan: {plan.duration_s:.3f} s through {len(plan.waypoints)} waypoints, minimum clearance "
             f"{plan.min_clearance_m * 1000:.1f} mm, {' to '.join(plan.closest_pair)} (required "
             f"{plan.clearance_m * 1000:.1f} mm)",
             "waypoints (rad): " + " ".join(JOINTS)]
    lines += ["  " + " ".join(f"{v:+.4f}" for v in q) for q in plan.waypoints]
    lines += [f"peak joint velocity {velocity_ratio * 100:.1f} % and acceleration {acceleration_ratio * 100:.1f} % "
              f"of the limits ({limits.velocity.max():.3f} rad/s, {limits.acceleration.max():.3f} rad/s^2)",
              f"servoJ stream: {len(samples)} samples at {limits.rate_hz:g} Hz",
              "planning time: " + ", ".join(f"{k[:-2]} {v * 1000:.1f} ms" for k, v in plan.stats.items()
                                            if k.endswith("_s"))]
    return lines


def write_profile_plot(plan: MotionPlan, limits: MotionLimits, path) -> None:
    """PNG of joint position, velocity and acceleration against time, with the limits dashed (InputError when the
    file cannot be written)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = plan.trajectory.samples(limits.rate_hz)[:, 0]
    q, qd, qdd = plan.trajectory.state(t)
    figure, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for axis, values, label, limit in ((axes[0], q, "position (rad)", None),
                                       (axes[1], qd, "velocity (rad/s)", limits.velocity.max()),
                                       (axes[2], qdd, "acceleration (rad/s^2)", limits.acceleration.max())):
        for joint in range(6):
            axis.plot(t, values[:, joint], label=JOINTS[joint])
        if limit is not None:
            for sign in (-1, 1):
                axis.axhline(sign * limit, color="k", linestyle="--", linewidth=0.8)
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[0].legend(ncol=6, fontsize=8)
    axes[0].set_title(f"planned motion: {plan.duration_s:.3f} s, min clearance {plan.min_clearance_m * 1000:.1f} mm")
    axes[2].set_xlabel("time (s)")
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100)
    plt.close(figure)
    try:
        atomic_write_bytes(path, buffer.getvalue())
    except OSError as exc:
        raise InputError(f"cannot write the plot: {exc.strerror or exc.__class__.__name__}", path) from None
