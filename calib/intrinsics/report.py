"""The PNG report beside camera.yaml: per-view errors, corner coverage, residual vectors, and the maps that say how
well the model projects: its projection uncertainty and the cross-validation difference between two halves."""

from __future__ import annotations

import io
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from calib.intrinsics.data_quality import corner_coverage_counts  # noqa: E402


def _per_view_panel(ax, result):
    names = [f.view.name for f in result.fits]
    rms = [f.rms_px for f in result.fits]
    colours = ["tab:red" if f.rejected else "tab:blue" for f in result.fits]
    ax.bar(range(len(names)), rms, color=colours)
    ax.axhline(result.rms_px, color="k", linestyle="--", linewidth=1, label=f"overall RMS {result.rms_px:.3f} px")
    ax.set_xticks(range(len(names)), names, rotation=70, fontsize=7)
    ax.set_ylabel("RMS reprojection error (px)")
    ax.set_title("Per-view error (red: rejected)")
    ax.legend(fontsize=8)


def _coverage_panel(ax, result):
    points = np.vstack([f.view.image_points_px for f in result.used])
    counts = corner_coverage_counts(points, result.image_size_px)
    width, height = result.image_size_px
    shown = ax.imshow(counts, extent=(0, width, height, 0), cmap="viridis", interpolation="nearest")
    ax.set_title("Corner coverage (corners per cell)")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    plt.colorbar(shown, ax=ax, fraction=0.035)


def _residual_panel(ax, result):
    """Residual vectors of the used views, magnified, with a scale bar in px; the worst view's drawn in red."""
    width, height = result.image_size_px
    points = np.vstack([f.view.image_points_px for f in result.used])
    residuals = np.vstack([f.residuals_px for f in result.used])
    p95 = max(float(np.percentile(np.linalg.norm(residuals, axis=1), 95)), 1e-9)
    scale = 0.05 * width / p95
    arrows = ax.quiver(points[:, 0], points[:, 1], residuals[:, 0] * scale, residuals[:, 1] * scale,
                       angles="xy", scale_units="xy", scale=1, width=0.002, color="tab:purple")
    worst = max(result.fits, key=lambda f: f.rms_px)
    if not worst.rejected:
        w_points, w_res = worst.view.image_points_px, worst.residuals_px * scale
        ax.quiver(w_points[:, 0], w_points[:, 1], w_res[:, 0], w_res[:, 1], angles="xy", scale_units="xy", scale=1,
                  width=0.003, color="tab:red")
    bar_px = float(f"{p95:.1g}")
    ax.quiverkey(arrows, 0.06, 0.05, bar_px * scale, f"{bar_px:g} px residual", labelpos="E", coordinates="axes",
                 fontproperties={"size": 8})
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_aspect("equal")
    ax.set_title(f"Residual vectors (x{scale:.0f}; red: worst view {worst.view.name})", fontsize=9, loc="left")


def _image_map_panel(ax, image_map, image_size_px, title):
    """A heat map of an `ImageMap` (px) over the image, with the centre and corner values written on it."""
    width, height = image_size_px
    if image_map is None:
        ax.axis("off")
        ax.set_title(title + ": too few views", fontsize=9)
        return
    shown = ax.imshow(image_map.values_px, extent=(0, width, height, 0), cmap="magma", interpolation="bilinear")
    ax.contour(image_map.grid_px[..., 0], image_map.grid_px[..., 1], image_map.values_px, colors="w",
               linewidths=0.6, levels=5)
    for name, value in image_map.at_corners_and_centre().items():
        u = {"centre": width / 2, "top_left": 0.1 * width, "bottom_left": 0.1 * width}.get(name, 0.9 * width)
        v = {"centre": height / 2, "top_left": 0.08 * height, "top_right": 0.08 * height}.get(name, 0.92 * height)
        ax.text(u, v, f"{value:.2f}", color="white", fontsize=10, fontweight="bold", ha="center", va="center",
                bbox={"facecolor": "black", "alpha": 0.7, "edgecolor": "none", "pad": 2})
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("u (px)")
    plt.colorbar(shown, ax=ax, fraction=0.035, label="px")


DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")  # OpenCV's order


def camera_lines(result) -> list[str]:
    """The fitted camera as text: fx fy cx cy and each distortion coefficient, with their 1-sigma when known."""
    K, sd = result.camera_matrix, result.std_devs

    def value(name, number, digits):
        sigma = f" +-{sd[name]:.{digits}f}" if name in sd else ""
        return f"{name} {number:.{digits}f}{sigma}"

    lines = ["  ".join(value(n, K[r, c], 2) for n, r, c in (("fx", 0, 0), ("fy", 1, 1))) + " px",
             "  ".join(value(n, K[r, c], 2) for n, r, c in (("cx", 0, 2), ("cy", 1, 2))) + " px",
             f"distortion ({result.options.ros_model}):"]
    coefficients = [value(n, v, 5) for n, v in zip(DISTORTION_NAMES, np.ravel(result.dist_coeffs))]
    lines += ["  " + "  ".join(coefficients[i:i + 2]) for i in range(0, len(coefficients), 2)]
    return lines


def intrinsics_report_png(run, worst_view_text: str, title: str) -> bytes:
    """Render the six-panel report, the worst-view explanation and the weak-data advice; returns the PNG bytes.

    The layout is fixed (no tight-layout pass, which would draw every text twice).
    """
    result = run.result
    figure = plt.figure(figsize=(15, 10.5))
    grid = figure.add_gridspec(3, 3, height_ratios=[5, 5, 1.8], left=0.05, right=0.97, top=0.93, bottom=0.03,
                               wspace=0.3, hspace=0.35)
    _per_view_panel(figure.add_subplot(grid[0, 0]), result)
    _coverage_panel(figure.add_subplot(grid[0, 1]), result)
    _residual_panel(figure.add_subplot(grid[0, 2]), result)
    distance = f" at {run.working_distance_m:.2f} m" if run.working_distance_m else ""
    _image_map_panel(figure.add_subplot(grid[1, 0]), run.uncertainty, result.image_size_px,
                     f"Projection uncertainty{distance} (1-sigma px)")
    _image_map_panel(figure.add_subplot(grid[1, 1]), run.cross_validation, result.image_size_px,
                     "Cross-validation: two halves of the views differ by (px)")
    model = figure.add_subplot(grid[1, 2])
    model.axis("off")
    model.text(0, 1, "\n".join(camera_lines(result)), va="top", fontsize=10, family="monospace")
    lines = [f"model: {result.options.ros_model}, fix_k3={result.options.fix_k3}, "
             f"zero_tangential={result.options.zero_tangential}, fix_aspect={result.options.fix_aspect}"]
    if run.model_choice is not None:
        lines.append(run.model_choice.sentence())
    if run.verdict is not None:
        lines.append("verdict: " + ("PASS" if run.verdict.passed else "FAIL: " + "; ".join(run.verdict.failures)))
    lines += [f"weak data: {finding.message}. Advice: {finding.advice}" for finding in run.findings] or \
        ["weak data: none found (views, coverage, tilt and fx precision are sufficient)"]
    model.text(0, 0.62, "\n".join(textwrap.fill(line, 62) for line in lines), va="top", fontsize=8,
               family="monospace")
    note = figure.add_subplot(grid[2, :])
    note.axis("off")
    note.text(0, 0.95, "\n".join(textwrap.wrap(worst_view_text, 170)), va="top", fontsize=9, family="monospace")
    figure.suptitle(title)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=80)
    plt.close(figure)
    return buffer.getvalue()
