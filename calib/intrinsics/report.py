"""The PNG report beside camera.yaml: per-view errors, corner coverage, residual vectors, and the maps that say how
well the model projects: its projection uncertainty and the cross-validation difference between two halves.

It is drawn with OpenCV (lines, filled rectangles, Hershey text and its colour maps into one 1500 x 1050 px image,
then PNG-encoded): a few tens of milliseconds, where a plotting library would cost more to import than the whole
calibration takes. Colours are matplotlib's (tab:blue bars, viridis coverage, magma maps), in OpenCV's BGR order.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass

import cv2
import numpy as np

from calib.intrinsics.data_quality import corner_coverage_counts

REPORT_SIZE_PX = (1500, 1050)  # width, height
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_SMALL, _NORMAL, _LARGE = 0.38, 0.45, 0.7  # font scales: ticks, text, the title
_BLACK, _WHITE = (0, 0, 0), (255, 255, 255)
_BLUE, _RED, _PURPLE = (180, 119, 31), (40, 39, 214), (189, 103, 148)
# panel boxes (left, top, width, height) in px: two rows of three, then the worst-view note
_COLUMNS = (40, 530, 1020)
_ROWS = (60, 500)
_PANEL_SIZE = (450, 390)
_NOTE_TOP = 930
_MAX_LABEL_CHARACTERS = 18  # longer view names are shortened under the bars (their middle dropped)


@dataclass(frozen=True)
class _Axes:
    """A plot area of the report: its pixel rectangle and the data ranges it shows. `x_range` and `y_range` are
    (value at the left or top edge, value at the right or bottom edge), so image rows can run downward."""

    left: int
    top: int
    width: int
    height: int
    x_range: tuple[float, float]
    y_range: tuple[float, float]

    def to_px(self, x, y) -> np.ndarray:
        """Data coordinates (arrays of equal shape) to report pixels, (..., 2) floats."""
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        u = self.left + (np.asarray(x, dtype=np.float64) - x0) / (x1 - x0) * self.width
        v = self.top + (np.asarray(y, dtype=np.float64) - y0) / (y1 - y0) * self.height
        return np.stack([u, v], axis=-1)

    @property
    def right(self) -> int:
        return self.left + self.width

    @property
    def bottom(self) -> int:
        return self.top + self.height


def _point(xy) -> tuple[int, int]:
    return int(round(float(xy[0]))), int(round(float(xy[1])))


def _text(canvas, text, x, y, scale=_NORMAL, colour=_BLACK, align="left", valign="baseline", thickness=1):
    """Write one line with its anchor at (x, y) px: `align` left/centre/right, `valign` baseline/centre/top."""
    (width, height), _ = cv2.getTextSize(text, _FONT, scale, thickness)
    x -= {"left": 0, "centre": width / 2, "right": width}[align]
    y += {"baseline": 0, "centre": height / 2, "top": height}[valign]
    cv2.putText(canvas, text, _point((x, y)), _FONT, scale, colour, thickness, cv2.LINE_AA)


def _characters_per_line(width_px, scale) -> int:
    """How many average characters of the report font fit in `width_px`."""
    (width, _), _ = cv2.getTextSize("abcdefghijklmnopqrstuvwxyz0123456789 ", _FONT, scale, 1)
    return max(10, int(width_px / (width / 37)))


def _vertical_text(canvas, text, x, y, scale=_SMALL):
    """Write `text` turned 90 degrees counter-clockwise, its end at the top-centre point (x, y) px."""
    (width, height), baseline = cv2.getTextSize(text, _FONT, scale, 1)
    label = np.full((height + baseline + 2, width + 2, 3), 255, np.uint8)
    cv2.putText(label, text, (1, height + 1), _FONT, scale, _BLACK, 1, cv2.LINE_AA)
    label = cv2.rotate(label, cv2.ROTATE_90_COUNTERCLOCKWISE)
    left = int(round(x - label.shape[1] / 2))
    rows = slice(y, min(y + label.shape[0], canvas.shape[0]))
    columns = slice(max(left, 0), min(left + label.shape[1], canvas.shape[1]))
    patch = label[: rows.stop - rows.start, columns.start - left : columns.stop - left]
    canvas[rows, columns] = np.minimum(canvas[rows, columns], patch)


def _nice_ticks(low, high, count=5) -> np.ndarray:
    """Round tick values (1, 2 or 5 times a power of ten apart) within [low, high], about `count` of them."""
    span = high - low
    if not span > 0:
        return np.array([low])
    raw = span / count
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw)
    first = math.ceil(low / step - 1e-9) * step
    return np.arange(first, high + step * 1e-9, step)


def _tick_label(value, ticks) -> str:
    """A tick value with as many decimals as the tick step needs."""
    step = abs(ticks[1] - ticks[0]) if len(ticks) > 1 else abs(value) or 1.0
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    return f"{value:.{decimals}f}"


def _frame(canvas, axes, x_ticks=True, y_ticks=True, x_label="", y_label=""):
    """The axes' box, tick marks and tick labels along the bottom and left edges, and the axis labels."""
    cv2.rectangle(canvas, (axes.left, axes.top), (axes.right, axes.bottom), _BLACK, 1)
    if x_ticks:
        ticks = _nice_ticks(min(axes.x_range), max(axes.x_range))
        for value in ticks:
            u = axes.to_px(value, axes.y_range[0])[0]
            cv2.line(canvas, _point((u, axes.bottom)), _point((u, axes.bottom + 4)), _BLACK, 1)
            _text(canvas, _tick_label(value, ticks), u, axes.bottom + 8, _SMALL, align="centre", valign="top")
    if y_ticks:
        ticks = _nice_ticks(min(axes.y_range), max(axes.y_range))
        for value in ticks:
            v = axes.to_px(axes.x_range[0], value)[1]
            cv2.line(canvas, _point((axes.left - 4, v)), _point((axes.left, v)), _BLACK, 1)
            _text(canvas, _tick_label(value, ticks), axes.left - 7, v, _SMALL, align="right", valign="centre")
    if x_label:
        _text(canvas, x_label, (axes.left + axes.right) / 2, axes.bottom + 38, _SMALL, align="centre")
    if y_label:
        _vertical_text(canvas, y_label, axes.left - 48, (axes.top + axes.bottom) // 2 - 60)


def _title(canvas, box, text, scale=_NORMAL):
    left, top, width, _ = box
    _text(canvas, text, left + width / 2, top + 14, scale, align="centre")


def _image_axes(box, image_size_px, colour_bar) -> _Axes:
    """Axes showing the image (u right, v down) at its own aspect ratio, as large as the panel allows."""
    left, top, width, height = box
    room_w, room_h = width - 70 - (70 if colour_bar else 0), height - 80
    scale = min(room_w / image_size_px[0], room_h / image_size_px[1])
    w, h = int(image_size_px[0] * scale), int(image_size_px[1] * scale)
    return _Axes(left + 60 + (room_w - w) // 2, top + 30, w, h, (0, image_size_px[0]), (0, image_size_px[1]))


def _paint(canvas, axes, values, low, high, colour_map, interpolation):
    """Fill the axes with `values` (rows x cols) in a colour map scaled from `low` to `high`."""
    scaled = np.clip((values - low) / max(high - low, 1e-12), 0.0, 1.0)
    resized = cv2.resize(scaled.astype(np.float32), (axes.width, axes.height), interpolation=interpolation)
    canvas[axes.top : axes.bottom, axes.left : axes.right] = cv2.applyColorMap(
        np.rint(resized * 255).astype(np.uint8), colour_map)
    return resized


def _colour_bar(canvas, axes, low, high, colour_map, label=""):
    """A vertical colour scale right of the axes, low at the bottom, with round tick values."""
    left, width = axes.right + 15, 14
    ramp = np.linspace(255, 0, axes.height).astype(np.uint8)[:, None].repeat(width, axis=1)
    canvas[axes.top : axes.bottom, left : left + width] = cv2.applyColorMap(ramp, colour_map)
    cv2.rectangle(canvas, (left, axes.top), (left + width, axes.bottom), _BLACK, 1)
    ticks = _nice_ticks(low, high)
    for value in ticks:
        v = axes.bottom - (value - low) / max(high - low, 1e-12) * axes.height
        cv2.line(canvas, _point((left + width, v)), _point((left + width + 4, v)), _BLACK, 1)
        _text(canvas, _tick_label(value, ticks), left + width + 7, v, _SMALL, valign="centre")
    if label:
        _text(canvas, label, left + width + 45, (axes.top + axes.bottom) / 2, _SMALL, valign="centre")


def _dashed(canvas, u_from, u_to, v):
    """A horizontal dashed black line at row v from u_from to u_to (px)."""
    for u in range(int(u_from), int(u_to), 10):
        cv2.line(canvas, _point((u, v)), _point((min(u + 6, u_to), v)), _BLACK, 1)


def _per_view_panel(canvas, box, result):
    """Bars of each view's RMS (px; red: rejected), the overall RMS dashed, view names below."""
    left, top, width, height = box
    fits = result.fits
    highest = max([f.rms_px for f in fits] + [result.rms_px]) * 1.1
    axes = _Axes(left + 60, top + 30, width - 70, height - 130, (-0.5, len(fits) - 0.5), (highest, 0.0))
    for index, fit in enumerate(fits):
        corner_a, corner_b = axes.to_px(index - 0.4, fit.rms_px), axes.to_px(index + 0.4, 0.0)
        cv2.rectangle(canvas, _point(corner_a), _point(corner_b), _RED if fit.rejected else _BLUE, cv2.FILLED)
    _dashed(canvas, axes.left, axes.right, axes.to_px(0, result.rms_px)[1])
    _dashed(canvas, axes.left + 10, axes.left + 30, axes.top + 14)
    _text(canvas, f"overall RMS {result.rms_px:.3f} px", axes.left + 36, axes.top + 14, _SMALL, valign="centre")
    _frame(canvas, axes, x_ticks=False, y_label="RMS reprojection error (px)")
    step = max(1, math.ceil(len(fits) / (axes.width / 12)))
    for index in range(0, len(fits), step):
        name = fits[index].view.name
        label = name if len(name) <= _MAX_LABEL_CHARACTERS else name[:8] + ".." + name[-8:]
        _vertical_text(canvas, label, int(axes.to_px(index, 0)[0]), axes.bottom + 4)
    _title(canvas, box, "Per-view error (red: rejected)")


def _coverage_panel(canvas, box, result):
    """Corners per cell of the coverage grid (calib.intrinsics.data_quality), over the image."""
    points = np.vstack([f.view.image_points_px for f in result.used])
    counts = corner_coverage_counts(points, result.image_size_px)
    axes = _image_axes(box, result.image_size_px, colour_bar=True)
    top = max(int(counts.max()), 1)
    _paint(canvas, axes, counts.astype(np.float64), 0, top, cv2.COLORMAP_VIRIDIS, cv2.INTER_NEAREST)
    _frame(canvas, axes, x_label="u (px)", y_label="v (px)")
    _colour_bar(canvas, axes, 0, top, cv2.COLORMAP_VIRIDIS)
    _title(canvas, box, "Corner coverage (corners per cell)")


def _arrows(canvas, tails, heads, colour, tip_fraction=0.25):
    """Arrows from tails to heads (N x 2 px each), all in one polyline call: the shaft, then two barbs at the head
    `tip_fraction` of the arrow long, 45 degrees off the shaft."""
    back = tails - heads
    barbs = [heads + tip_fraction * back @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
             for a in (np.pi / 4, -np.pi / 4)]
    strokes = np.stack([tails, heads, barbs[0], heads, barbs[1]], axis=1)
    cv2.polylines(canvas, np.rint(strokes).astype(np.int32), False, colour, 1, cv2.LINE_AA)


def _residual_panel(canvas, box, result):
    """Residual vectors of the used views, magnified, with a scale bar in px; the worst view's drawn in red."""
    width, height = result.image_size_px
    axes = _image_axes(box, result.image_size_px, colour_bar=False)
    points = np.vstack([f.view.image_points_px for f in result.used])
    residuals = np.vstack([f.residuals_px for f in result.used])
    p95 = max(float(np.percentile(np.linalg.norm(residuals, axis=1), 95)), 1e-9)
    scale = 0.05 * width / p95
    worst = max(result.fits, key=lambda f: f.rms_px)
    drawn = [(points, residuals, _PURPLE)]
    if not worst.rejected:
        drawn.append((worst.view.image_points_px, worst.residuals_px, _RED))
    region, origin = canvas[axes.top : axes.bottom, axes.left : axes.right], (axes.left, axes.top)
    for starts, vectors, colour in drawn:  # drawn into the axes alone: arrows leaving them are cut at the frame
        _arrows(region, axes.to_px(*starts.T) - origin, axes.to_px(*(starts + vectors * scale).T) - origin, colour)
    bar_px = float(f"{p95:.1g}")
    tail = np.array([[axes.left + 12.0, axes.bottom - 14.0]])
    head = tail + [[bar_px * scale * axes.width / width, 0.0]]
    label = f"{bar_px:g} px residual"
    (label_w, label_h), _ = cv2.getTextSize(label, _FONT, _SMALL, 1)
    cv2.rectangle(canvas, _point(tail[0] - 6), _point((head[0, 0] + label_w + 12, tail[0, 1] + label_h)), _WHITE,
                  cv2.FILLED)
    _arrows(canvas, tail, head, _PURPLE)
    _text(canvas, label, head[0, 0] + 6, tail[0, 1], _SMALL, valign="centre")
    _frame(canvas, axes, x_label="u (px)", y_label="v (px)")
    _title(canvas, box, f"Residual vectors (x{scale:.0f}; red: worst view {worst.view.name})", _SMALL)


def _image_map_panel(canvas, box, image_map, image_size_px, title):
    """A heat map of an `ImageMap` (px) over the image, with iso-lines and the centre and corner values on it."""
    if image_map is None:
        _title(canvas, box, title + ": too few views", _SMALL)
        return
    width, height = image_size_px
    axes = _image_axes(box, image_size_px, colour_bar=True)
    values = image_map.values_px
    low, high = float(values.min()), float(values.max())
    shown = _paint(canvas, axes, values, low, high, cv2.COLORMAP_MAGMA, cv2.INTER_LINEAR)
    region = canvas[axes.top : axes.bottom, axes.left : axes.right]
    for level in _nice_ticks(low, high):
        if low < level < high:
            threshold = np.float32((level - low) / max(high - low, 1e-12))
            contours, _ = cv2.findContours((shown >= threshold).astype(np.uint8), cv2.RETR_LIST,
                                           cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(region, contours, -1, _WHITE, 1, cv2.LINE_AA)
    places = {"centre": (0.5, 0.5), "top_left": (0.1, 0.08), "top_right": (0.9, 0.08), "bottom_left": (0.1, 0.92),
              "bottom_right": (0.9, 0.92)}
    for name, value in image_map.at_corners_and_centre().items():
        u, v = axes.to_px(places[name][0] * width, places[name][1] * height)
        label = f"{value:.2f}"
        (w, h), _ = cv2.getTextSize(label, _FONT, _NORMAL, 2)
        cv2.rectangle(canvas, _point((u - w / 2 - 3, v - h / 2 - 4)), _point((u + w / 2 + 3, v + h / 2 + 4)),
                      (30, 30, 30), cv2.FILLED)
        _text(canvas, label, u, v, _NORMAL, _WHITE, align="centre", valign="centre", thickness=2)
    _frame(canvas, axes, x_label="u (px)")
    _colour_bar(canvas, axes, low, high, cv2.COLORMAP_MAGMA, "px")
    _title(canvas, box, title, _SMALL)


def _text_block(canvas, left, top, lines, scale, line_px) -> int:
    """Write lines downward from (left, top) px; returns the y below the last one."""
    y = top
    for line in lines:
        _text(canvas, line, left, y, scale, valign="top")
        y += line_px
    return y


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


def _model_panel(canvas, box, run):
    """The fitted values, the model options, the automatic choice, the verdict and the weak-data advice."""
    left, top, width, _ = box
    result = run.result
    y = _text_block(canvas, left, top + 10, camera_lines(result), _NORMAL, 20) + 14
    lines = [f"model: {result.options.ros_model}, fix_k3={result.options.fix_k3}, "
             f"zero_tangential={result.options.zero_tangential}, fix_aspect={result.options.fix_aspect}"]
    if run.model_choice is not None:
        lines.append(run.model_choice.sentence())
    if run.verdict is not None:
        lines.append("verdict: " + ("PASS" if run.verdict.passed else "FAIL: " + "; ".join(run.verdict.failures)))
    lines += [f"weak data: {finding.message}. Advice: {finding.advice}" for finding in run.findings] or \
        ["weak data: none found (views, coverage, tilt and fx precision are sufficient)"]
    columns = _characters_per_line(width, _SMALL)
    _text_block(canvas, left, y, [part for line in lines for part in textwrap.wrap(line, columns)], _SMALL, 15)


def intrinsics_report_png(run, worst_view_text: str, title: str) -> bytes:
    """Render the six-panel report, the worst-view explanation and the weak-data advice; returns the PNG bytes."""
    result = run.result
    canvas = np.full((REPORT_SIZE_PX[1], REPORT_SIZE_PX[0], 3), 255, np.uint8)
    _text(canvas, title, REPORT_SIZE_PX[0] / 2, 30, _LARGE, align="centre", thickness=2)
    boxes = [(left, top, *_PANEL_SIZE) for top in _ROWS for left in _COLUMNS]
    _per_view_panel(canvas, boxes[0], result)
    _coverage_panel(canvas, boxes[1], result)
    _residual_panel(canvas, boxes[2], result)
    distance = f" at {run.working_distance_m:.2f} m" if run.working_distance_m else ""
    _image_map_panel(canvas, boxes[3], run.uncertainty, result.image_size_px,
                     f"Projection uncertainty{distance} (1-sigma px)")
    _image_map_panel(canvas, boxes[4], run.cross_validation, result.image_size_px,
                     "Cross-validation: two halves of the views differ by (px)")
    _model_panel(canvas, boxes[5], run)
    note_width = REPORT_SIZE_PX[0] - 2 * _COLUMNS[0]
    _text_block(canvas, _COLUMNS[0], _NOTE_TOP, textwrap.wrap(worst_view_text, _characters_per_line(
        note_width, _NORMAL)), _NORMAL, 20)
    encoded, png = cv2.imencode(".png", canvas)
    if not encoded:
        raise RuntimeError("OpenCV could not encode the report as PNG")
    return png.tobytes()
