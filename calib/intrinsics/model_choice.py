"""Choosing the distortion model by how well it predicts boards it has not seen, when the data are weak.

With few views, or corners that leave the image corners empty, the full 5-coefficient plumb_bob model has more
freedom than the data constrain: k3 only matters where there are no corners, and the tangential terms p1, p2 trade
against the principal point (correlations of 0.95 on a set covering the central 40 % of the image). Dropping a
term then costs almost nothing in RMS, and the fits of all candidates look alike, but a dropped tangential term
can move cx, cy by a pixel: a bias no reported uncertainty shows. The candidates: the full model, k3 fixed,
tangential zeroed, both.

Each candidate is solved on all views (cv2.calibrateCamera warm-started from the default solve) and scored by
`FOLDS`-fold cross-validation over whole views: with the model solved on the other folds, each held-out view's board
pose is fitted on one half of its corners (left, right, top, bottom half of the board in turn) and the other half is
predicted; the score is the RMS (px) of those predictions. The pose never sees the corners it is scored on, so the
score measures how the model extrapolates across a board, not how well a pose absorbs its error. The refits are
linearised (`prediction_errors_px2`): one solve per candidate instead of one per fold; against real refits the scores
agree to 0.1 % (tests/test_intrinsics_model_choice.py). Two scores differ beyond noise when the mean of the per-view
differences of squared error exceeds `NOISE_SIGMAS` standard errors.

Each term group (k3; p1 and p2) is then decided on its own: dropped when every candidate keeping it predicts worse
beyond noise, kept when every candidate without it does. When the scores cannot decide, it is dropped only if it is
not significant (|estimate| / 1-sigma below `SIGNIFICANT_SIGMAS` for each term, 1-sigma from the solve) and
dropping it moves the principal point by at most `SHIFT_SIGMAS` of the principal point's 1-sigma; otherwise it is
kept with its uncertainty: keeping a null term costs variance, which the uncertainty reports, while dropping a real
one costs a bias, which nothing reports. The choice says which terms were kept or dropped and why, and how far each
candidate's principal point lies from the chosen one's (the bias risk).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib.intrinsics.data_quality import RECOMMENDED_VIEWS, sparse_zones
from calib.intrinsics.uncertainty import view_jacobians
from calib.intrinsics.zhang import MIN_VIEWS, ModelOptions, ZhangResult, calibrate_zhang, concurrently

FOLDS = 5
NOISE_SIGMAS = 2.0
SIGNIFICANT_SIGMAS = 2.0
SHIFT_SIGMAS = 0.5
CANDIDATES = (
    ("full 5-coefficient model", {}),
    ("k3 fixed", {"fix_k3": True}),
    ("zero tangential", {"zero_tangential": True}),
    ("k3 fixed, zero tangential", {"fix_k3": True, "zero_tangential": True}),
)
# term group: (the ModelOptions flag that drops it, its coefficients)
TERM_GROUPS = {"k3": ("fix_k3", ("k3",)), "tangential": ("zero_tangential", ("p1", "p2"))}
_IMAGE_CORNER_ZONES = ("top-left", "top-right", "bottom-left", "bottom-right")
_MIN_HALF_CORNERS = 4


@dataclass(frozen=True)
class TermDecision:
    """Whether a term group was kept, why, its estimates and their significance (|estimate| / 1-sigma) in the full
    model, and the principal-point shift (px, cx then cy) that dropping it alone causes."""

    kept: bool
    reason: str
    estimates: dict
    significance: dict
    principal_point_shift_px: tuple

    def as_dict(self) -> dict:
        """The record in camera.yaml's `calibration.model_choice.terms`."""
        return {"kept": self.kept, "reason": self.reason,
                "estimates": {k: round(v, 7) for k, v in self.estimates.items()},
                "significance_sigmas": {k: round(v, 2) for k, v in self.significance.items()},
                "principal_point_shift_if_dropped_px": [round(v, 4) for v in self.principal_point_shift_px]}


@dataclass(frozen=True)
class ModelChoice:
    """The options chosen and their label, why a choice was made, each candidate's cross-validated prediction RMS
    (px, empty when the views are too few to fold) and the noise of a score difference (px), the decision per term
    group, each candidate's principal point minus the chosen one's (px), and the chosen model solved on all the
    views it was scored on (`solved`)."""

    options: ModelOptions
    label: str
    trigger: str
    prediction_rms_px: dict = field(default_factory=dict)
    score_noise_px: float | None = None
    terms: dict = field(default_factory=dict)
    principal_point_shift_px: dict = field(default_factory=dict)
    solved: ZhangResult | None = field(default=None, compare=False)

    def lines(self) -> list[str]:
        """Two lines for the console and the report: the choice with its scores, then the bias risk."""
        if self.prediction_rms_px:
            scores = ", ".join(f"{name} {value:.4f}" for name, value in self.prediction_rms_px.items())
            scored = (f"; {FOLDS}-fold prediction of held-out boards (RMS px): {scores} "
                      f"(noise {self.score_noise_px:.4f})")
        else:
            scored = "; too few views to fold, decided on significance and bias alone"
        terms = "; ".join(f"{'k3' if group == 'k3' else 'p1, p2'} {'kept' if d.kept else 'dropped'}: {d.reason}"
                          for group, d in self.terms.items())
        shifts = ", ".join(f"{name} ({dx:+.2f}, {dy:+.2f})" for name, (dx, dy) in self.principal_point_shift_px.items()
                           if name != self.label)
        return [f"model: {self.label}, chosen automatically ({self.trigger}){scored}",
                f"bias risk: {terms}; principal point of the other candidates vs this one (px): {shifts}"]

    def sentence(self) -> str:
        """The two lines of `lines`, joined."""
        return "\n".join(self.lines())

    def as_dict(self) -> dict:
        """The record in camera.yaml's `calibration.model_choice` (px where named so)."""
        return {"chosen": self.label, "trigger": self.trigger, "folds": FOLDS if self.prediction_rms_px else 0,
                "prediction_rms_px": {k: round(v, 5) for k, v in self.prediction_rms_px.items()},
                "score_noise_px": None if self.score_noise_px is None else round(self.score_noise_px, 5),
                "terms": {group: d.as_dict() for group, d in self.terms.items()},
                "bias_risk": {"principal_point_shift_px": {k: [round(v, 4) for v in shift]
                                                           for k, shift in self.principal_point_shift_px.items()}}}


def choice_trigger(result) -> str | None:
    """Why the data are too weak for the full model (few views, empty image corners), or None."""
    used = result.used
    if len(used) < RECOMMENDED_VIEWS:
        return f"only {len(used)} views"
    weak = [zone for zone in sparse_zones(np.vstack([f.view.image_points_px for f in used]), result.image_size_px)
            if zone in _IMAGE_CORNER_ZONES]
    if weak:
        return f"few corners in the image's {', '.join(weak)} corner(s)"
    return None


def board_halves(object_points_m) -> list[tuple[np.ndarray, np.ndarray]]:
    """(fit, predict) corner masks: each half of the board (by its x, then its y coordinate) fits, the opposite
    half is predicted. A half is used only with `_MIN_HALF_CORNERS` corners spanning both board axes."""
    def spans(mask):
        return mask.sum() >= _MIN_HALF_CORNERS and all(np.ptp(object_points_m[mask, a]) > 0 for a in (0, 1))

    pairs = []
    for axis in (0, 1):
        coordinate = object_points_m[:, axis]
        middle = np.median(coordinate)
        low, high = coordinate < middle, coordinate > middle
        if spans(low) and spans(high):
            pairs += [(low, high), (high, low)]
    return pairs


def half_board_error_px2(halves, pose_jacobian, residuals_px) -> float:
    """Mean squared error (px^2) of predicting each half of a board view from its pose fitted on the other half,
    linearised: `halves` from `board_halves`, `residuals_px` (2m, detected minus projected, interleaved u, v) at a
    pose whose Jacobian is `pose_jacobian` (2m x 6); the pose moves by the least-squares step of the fitting half's
    residuals. NaN when the view has no usable halves."""
    squared, count = 0.0, 0
    for fit_mask, predict_mask in halves:
        fit_rows, predict_rows = np.repeat(fit_mask, 2), np.repeat(predict_mask, 2)
        J = pose_jacobian[fit_rows]
        step = np.linalg.solve(J.T @ J, J.T @ residuals_px[fit_rows])
        error = residuals_px[predict_rows] - pose_jacobian[predict_rows] @ step
        squared += float(error @ error)
        count += int(predict_mask.sum())
    return squared / count if count else float("nan")


def fold_of_each_view(count: int) -> np.ndarray:
    """The fold (0 .. FOLDS-1) of each of `count` views: views dealt out in turn, so each fold spans the set."""
    return np.arange(count) % FOLDS


def prediction_errors_px2(result, halves) -> np.ndarray:
    """Per used view of `result`, the squared error (px^2, `half_board_error_px2`) of predicting its board halves
    with the model of `result` solved without the view's fold, linearised: leaving a fold out moves the intrinsics
    by one Gauss-Newton step of the reduced normal equations, the poses eliminated view by view (`ViewJacobian` in
    `calib.intrinsics.uncertainty`); the held-out view's residuals move with them, then its pose is fitted per
    half. `halves` holds `board_halves` of each used view. NaN for views without usable halves."""
    _, views = view_jacobians(result)
    folds = fold_of_each_view(len(views))
    schur, gradient = sum(v.schur for v in views), sum(v.gradient for v in views)
    errors = np.full(len(views), np.nan)
    for fold in range(FOLDS):
        members = np.nonzero(folds == fold)[0]
        shift = np.linalg.lstsq(schur - sum(views[i].schur for i in members),
                                gradient - sum(views[i].gradient for i in members), rcond=None)[0]
        for i in members:
            moved = views[i].residuals - views[i].intrinsic @ shift
            errors[i] = half_board_error_px2(halves[i], views[i].pose, moved)
    return errors


def cross_validated_scores(solved: dict) -> tuple[dict, set, float | None]:
    """Score each candidate ({label: its ZhangResult on the same views}) by `prediction_errors_px2`: (RMS px per
    label, the labels whose score is within noise of the best, the noise of a score difference in px). Views
    without usable halves in any candidate are left out; with fewer than two left, no label is scored."""
    halves = [board_halves(f.view.object_points_m) for f in next(iter(solved.values())).used]
    errors = {label: prediction_errors_px2(result, halves) for label, result in solved.items()}
    valid = np.all([np.isfinite(e) for e in errors.values()], axis=0)
    if valid.sum() < 2:
        return {}, set(solved), None
    scores = {label: float(np.sqrt(np.mean(e[valid]))) for label, e in errors.items()}
    best = min(scores, key=scores.get)
    within_noise, standard_errors = set(), []
    for label, e in errors.items():
        difference = e[valid] - errors[best][valid]
        standard_error = float(np.std(difference, ddof=1) / np.sqrt(difference.size))
        standard_errors.append(standard_error)
        if np.mean(difference) <= NOISE_SIGMAS * standard_error:
            within_noise.add(label)
    noise_px = float(np.sqrt(scores[best] ** 2 + NOISE_SIGMAS * max(standard_errors)) - scores[best])
    return scores, within_noise, noise_px


def _principal_point(result) -> np.ndarray:
    return np.array([result.camera_matrix[0, 2], result.camera_matrix[1, 2]])


def _can_fold(count: int) -> bool:
    return count >= FOLDS and count - int(np.ceil(count / FOLDS)) >= MIN_VIEWS


def _decide_term(flag, names, solved, options, base, cross_validated) -> TermDecision:
    """Keep or drop the term group that `flag` (a ModelOptions field) drops, by the rules of the module docstring;
    `solved` holds every candidate's solve, `cross_validated` the result of `cross_validated_scores`."""
    scores, within_noise, _ = cross_validated
    labels = list(solved)
    full = solved[labels[0]]
    estimates = {name: float(dict(zip(["k1", "k2", "p1", "p2", "k3"], full.dist_coeffs))[name]) for name in names}
    significance = {name: abs(estimates[name]) / full.std_devs[name] if full.std_devs[name] > 0 else float("inf")
                    for name in names}
    alone = next(label for label in labels if options[label] == replace(base, **{flag: True}))
    shift = _principal_point(solved[alone]) - _principal_point(full)
    shift_sigmas = float(np.max(np.abs(shift) / np.array([full.std_devs["cx"], full.std_devs["cy"]])))
    measured = max(significance.values())
    moved = f"({shift[0]:+.2f}, {shift[1]:+.2f}) px"
    if scores and not within_noise & {label for label in labels if not getattr(options[label], flag)}:
        kept, reason = False, "held-out boards are predicted better without it"
    elif scores and not within_noise & {label for label in labels if getattr(options[label], flag)}:
        kept, reason = True, "held-out boards are predicted better with it"
    elif measured >= SIGNIFICANT_SIGMAS:
        kept, reason = True, f"scores cannot decide; it is measured ({measured:.1f} sigma)"
    elif shift_sigmas > SHIFT_SIGMAS:
        kept, reason = True, f"scores cannot decide; dropping it would move the principal point by {moved}, " \
                             f"{shift_sigmas:.1f} sigma"
    else:
        kept, reason = False, f"scores cannot decide; not significant ({measured:.1f} sigma) and dropping it moves " \
                              f"the principal point by {moved} only"
    return TermDecision(kept, reason, estimates, significance, (float(shift[0]), float(shift[1])))


def choose_model(result, trigger: str) -> ModelChoice:
    """Score the candidates on `result`'s used views, decide each term group (module docstring), and return the
    choice with the chosen model solved on all those views. Should the decisions together name a candidate that
    predicts worse beyond noise, the best-scoring candidate is taken and the decisions it overrides say so."""
    views = [f.view for f in result.used]
    base = replace(result.options, fix_k3=False, zero_tangential=False)
    options = {label: replace(base, **changes) for label, changes in CANDIDATES}
    labels = [label for label, _ in CANDIDATES]
    solved = {label: result for label in labels if options[label] == result.options}
    unsolved = [label for label in labels if label not in solved]
    solved.update(zip(unsolved, concurrently(
        lambda label: calibrate_zhang(views, result.image_size_px, options[label], reject_outliers=False,
                                      initial=(result.camera_matrix, result.dist_coeffs)), unsolved)))
    solved = {label: solved[label] for label in labels}
    cross_validated = cross_validated_scores(solved) if _can_fold(len(views)) else ({}, set(labels), None)
    scores, within_noise, noise_px = cross_validated
    terms = {group: _decide_term(flag, names, solved, options, base, cross_validated)
             for group, (flag, names) in TERM_GROUPS.items()}
    drop = {TERM_GROUPS[group][0]: not decision.kept for group, decision in terms.items()}
    chosen = next(label for label in labels if options[label] == replace(base, **drop))
    if chosen not in within_noise:
        chosen = min(within_noise, key=scores.get)
        for group, decision in terms.items():
            if getattr(options[chosen], TERM_GROUPS[group][0]) == decision.kept:
                terms[group] = replace(decision, kept=not decision.kept,
                                       reason=f"{decision.reason}, overridden: the decisions together predict worse")
    shifts = {label: tuple(float(v) for v in _principal_point(solved[label]) - _principal_point(solved[chosen]))
              for label in labels}
    return ModelChoice(options[chosen], chosen, trigger, scores, noise_px, terms, shifts, solved[chosen])
