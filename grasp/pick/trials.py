"""`grasp trials`: full picks in fresh randomised simulated cells, every failure classified, and Table 4.

One cell process serves all trials; trial i resets its world to seed S + i (new racks, tubes, looks and camera
mount), calibrates that mount with the project's own pipeline (grasp.pick.trial_calibration, verified), and runs
one pick per method, each on the same freshly reset world (the learned cues' picks see path-traced colour frames,
as they were trained on) (each outcome is appended to outcomes.jsonl at once, so
an interrupted run keeps what it measured; `summaries_from_outcomes` rebuilds the table, and a resumed run skips the
(seed, method) picks the log already holds and reports the whole log). Each outcome carries the machine the cell's
physics ran on (CPU, vector extensions, MuJoCo, numpy and BLAS builds: sim.cell.machine) and the physics cycles
that fell behind the wall clock during the pick; `outcome_changes` compares two runs pick by pick.
The world's truth decides:
- success: the pick reported the tube placed and the world has it standing (tilt < MAX_STANDING_TILT_RAD) in a
  destination slot;
- otherwise, the first that applies: not_detected (no trustworthy top), fault (robot or device fault),
  unreachable (no plan), knocked_over (some tube tilted by more than KNOCKED_TILT_RAD; the target only if it was
  never placed), collision (a tube other
  than the target moved by more than MOVED_M), detection_off (the detected top is further from the true one than
  the fingers' clearance around that tube), slipped (the tube was grasped, or the gripper found no object, but
  it does not stand in the destination), other.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grasp.motion.robot_geometry import GripperModel
from grasp.pick.executor import PickRequest, open_session, pick_once
from grasp.pick.perception import PICK_METHODS, completion_method
from grasp.pick.record import append_record, read_records
from grasp.pick.trial_calibration import CAMERA_FILE, HANDEYE_FILE, calibrate_for_mount

FAILURE_CLASSES = ("not_detected", "detection_off", "collision", "knocked_over", "slipped", "fault", "unreachable",
                   "other")
MAX_STANDING_TILT_RAD = 0.2
OUTCOMES_LOG, PICK_LOG = "outcomes.jsonl", "trials.jsonl"  # in --out: one line per pick outcome, per pick record
CELL_FOLDER_PREFIX = "seed_"  # in --out: a folder per cell with its calibration
# The trials' emulated controller runs its clock and RTDE threads SCHED_FIFO at this priority where permitted (a
# real controller's are real-time): a second lane or the path tracer on the same cores otherwise starve it.
EMULATOR_RT_PRIORITY = 20
KNOCKED_TILT_RAD = 0.5
MOVED_M = 0.003
PAPER_SUCCESS = 0.93
LEARNED_SPP = 16  # the learned cues see path-traced frames, like their training renders
STAGES = ("completion", "tops", "planning", "frame_to_trajectory", "execution")


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval (95 % for z = 1.96) of a success rate."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


def available_methods(requested: str) -> list[str]:
    """The methods of `--method` (all: every one that can run here; learned only when installed)."""
    if requested != "all":
        completion_method(requested)  # InputError when it cannot run here
        return [requested]
    names = []
    for name in PICK_METHODS:
        try:
            completion_method(name)
        except Exception:  # noqa: BLE001 - a method that is not installed is left out of "all"
            continue
        names.append(name)
    return names


def _by_id(tubes) -> dict:
    return {t["id"]: t for t in tubes}


def classify(record: dict, before: list, after: list) -> str:
    """'success' or the failure class of one pick (see the module docstring)."""
    attempt = record["attempts"][-1] if record["attempts"] else None
    target = (attempt or {}).get("true_tube") or {}
    now = _by_id(after)
    placed = now.get(target.get("id"), {})
    standing_in_destination = bool(placed.get("slot")) and placed["slot"]["rack"] == "destination" \
        and placed.get("tilt_rad", 1.0) < MAX_STANDING_TILT_RAD
    if record["ok"] and standing_in_destination:
        return "success"
    if record["cause"] in ("not_detected", "gate"):
        return "not_detected"
    if record["cause"] in ("fault", "device"):
        return "fault"
    if record["cause"] == "unreachable":
        return "unreachable"
    was = _by_id(before)
    if any(t["tilt_rad"] > KNOCKED_TILT_RAD and was.get(t["id"], {}).get("tilt_rad", 0.0) <= KNOCKED_TILT_RAD
           and not (record["ok"] and t["id"] == target.get("id")) for t in after):
        return "knocked_over"
    for tube_id, tube in now.items():
        if tube_id != target.get("id") and tube_id in was and np.linalg.norm(
                np.asarray(tube["top_centre_m"]) - np.asarray(was[tube_id]["top_centre_m"])) > MOVED_M:
            return "collision"
    if target and target["top_error_m"] > (GripperModel().opening_m / 2 - was[target["id"]]["outer_radius_m"]):
        return "detection_off"
    if attempt is not None:
        return "slipped"
    return "other"


@dataclass
class MethodResult:
    """One method's trials: outcomes, detected-top errors (m) and stage times (s) per pick."""

    name: str
    outcomes: list = field(default_factory=list)
    top_errors_m: list = field(default_factory=list)
    stage_s: dict = field(default_factory=lambda: {stage: [] for stage in STAGES})

    def add(self, outcome: str, record: dict) -> None:
        """Count one pick."""
        self.outcomes.append(outcome)
        attempt = record["attempts"][-1] if record["attempts"] else None
        if attempt and attempt.get("true_tube"):
            self.top_errors_m.append(attempt["true_tube"]["top_error_m"])
        if attempt:
            times = attempt["timings_s"]
            for stage in STAGES[:-1]:
                if stage in times:
                    self.stage_s[stage].append(times[stage])
            moves = [v for k, v in times.items() if "+" in k or k in ("close", "open", "approach", "lower")]
            if moves:
                self.stage_s["execution"].append(float(sum(moves)))

    def summary(self) -> dict:
        """Counts, success rate and its Wilson 95 % interval, error median/p95 (mm), median stage times (ms)."""
        n, ok = len(self.outcomes), self.outcomes.count("success")
        low, high = wilson_interval(ok, n)
        errors = np.array(self.top_errors_m) * 1000
        return {"method": self.name, "trials": n, "successes": ok, "success_rate": ok / n if n else 0.0,
                "interval_95": [low, high],
                "top_error_mm": {"median": float(np.median(errors)) if len(errors) else None,
                                 "p95": float(np.percentile(errors, 95)) if len(errors) else None},
                "stage_ms": {s: float(np.median(v) * 1000) if v else None for s, v in self.stage_s.items()},
                "failures": {c: self.outcomes.count(c) for c in FAILURE_CLASSES if c in self.outcomes}}


def format_table(summaries: list[dict]) -> str:
    """Table 4 as Markdown, with the paper's success rate beside it."""
    lines = ["| method | success | 95 % interval | top error median / p95 (mm) | completion / tops / planning / "
             "frame->trajectory / execution (ms) | failures |",
             "|---|---|---|---|---|---|"]
    for s in summaries:
        error = s["top_error_mm"]
        err = f"{error['median']:.1f} / {error['p95']:.1f}" if error["median"] is not None else "-"
        stages = " / ".join(f"{s['stage_ms'][k]:.0f}" if s["stage_ms"][k] is not None else "-" for k in STAGES)
        failures = ", ".join(f"{k} {v}" for k, v in s["failures"].items()) or "-"
        lines.append(f"| {s['method']} | {s['successes']}/{s['trials']} ({100 * s['success_rate']:.0f} %) | "
                     f"{100 * s['interval_95'][0]:.0f}-{100 * s['interval_95'][1]:.0f} % | {err} | {stages} | "
                     f"{failures} |")
    lines.append(f"| paper (learned cues, real cell) | {100 * PAPER_SUCCESS:.0f} % | | | | |")
    return "\n".join(lines)


def pending_picks(count: int, seed: int, methods: list[str], done: set) -> list[tuple[int, int, list[str]]]:
    """(trial, cell seed, methods still to run) for each trial with something left, given the (seed, method)
    picks already done."""
    plan = [(trial, seed + trial, [m for m in methods if (seed + trial, m) not in done]) for trial in range(count)]
    return [entry for entry in plan if entry[2]]


def done_picks(path, views: str = "1") -> set[tuple[int, str]]:
    """The (cell seed, method) of every pick with this --views setting in an outcomes log (empty when there is
    no log)."""
    if not Path(path).exists():
        return set()
    return {(entry["seed"], entry["method"]) for entry in read_records(path) if entry.get("views", "1") == views}


def cell_folder(out_dir, seed: int) -> Path:
    """The folder of the calibration of the cell of `seed`: OUT/seed_SEED."""
    return Path(out_dir) / f"{CELL_FOLDER_PREFIX}{seed}"


def written_files(out_dir, seed: int, count: int) -> dict:
    """The files a run of the cells seed..seed+count-1 writes that could be an input, by what they are, for the check
    before it starts: the two logs, and camera.yaml and handeye.yaml of each of those cells whose folder is already
    in out_dir (an input is a file that exists)."""
    out_dir = Path(out_dir)
    files = {f"{name} in --out": out_dir / name for name in (OUTCOMES_LOG, PICK_LOG)}
    for folder in out_dir.glob(f"{CELL_FOLDER_PREFIX}*"):
        cell_seed = folder.name.removeprefix(CELL_FOLDER_PREFIX)
        if re.fullmatch(r"0|[1-9][0-9]*", cell_seed) and seed <= int(cell_seed) < seed + count:
            files.update({f"{name} of cell {cell_seed}": folder / name for name in (CAMERA_FILE, HANDEYE_FILE)})
    return files


def run_trials(host: str, count: int, seed: int, methods: list[str], camera_yaml, out_dir,
               on_pick=None, resume: bool = False, views: str = "1") -> list[dict]:
    """Run `count` trials of every method in one simulated cell on `host`, each pick fusing its target from
    `views` views (grasp pick --views); returns the per-method summaries.
    on_pick(trial, method, outcome, record) is called after each pick. With resume, the picks already in
    out_dir/outcomes.jsonl are not run again (no cell is started when none is left) and the summaries cover every
    pick of the requested seeds and methods in that log."""
    from sim.cell.launch import start_cell_process
    from sim.cell.world_client import WorldClient
    from sim.ur_emulator.faults import FaultClient

    out_dir = Path(out_dir)
    outcomes_log = out_dir / OUTCOMES_LOG
    plan = pending_picks(count, seed, methods, done_picks(outcomes_log, views) if resume else set())
    results = {name: MethodResult(name) for name in methods}
    if plan:
        with start_cell_process(host, seed=seed, rt_priority=EMULATOR_RT_PRIORITY) as cell, \
                WorldClient(cell.host, timeout_s=30.0) as world:
            machine = world.machine()
            for trial, trial_seed, names in plan:
                world.reset(trial_seed)
                mount = np.asarray(world.world()["T_ee_cam_true"])
                camera, handeye, _ = calibrate_for_mount(mount, camera_yaml, cell_folder(out_dir, trial_seed),
                                                         trial_seed)
                for name in names:
                    world.reset(trial_seed)
                    with FaultClient(cell.host) as faults:
                        faults.inject("clear")
                    request = PickRequest(host, host, f"sim:{host}", camera, handeye, method=name,
                                          log_path=out_dir / PICK_LOG, png_dir=out_dir / "png" / name,
                                          place=(0, 0), connect_timeout_s=30.0,
                                          photoreal_spp=LEARNED_SPP if name == "learned" else 0, views=views)
                    before, late_before = world.tubes(), world.physics()["late_cycles"]
                    session = open_session(request)
                    try:
                        record = pick_once(session)
                    finally:
                        session.close()
                    outcome = classify(record, before, world.tubes())
                    results[name].add(outcome, record)
                    append_record(outcomes_log, {"trial": trial, "seed": trial_seed, "method": name,
                                                 "views": views, "outcome": outcome, "record": record,
                                                 "machine": machine,
                                                 "late_physics_cycles": world.physics()["late_cycles"] - late_before})
                    if on_pick is not None:
                        on_pick(trial, name, outcome, record)
    if resume:
        return summaries_from_outcomes(outcomes_log, methods, seeds=range(seed, seed + count), views=views)
    return [results[name].summary() for name in methods]


def summaries_from_outcomes(path, methods=None, seeds=None, views: str | None = None) -> list[dict]:
    """The per-method summaries of an outcomes log (what run_trials appends after each pick), optionally only of
    the given methods, cell seeds and --views setting."""
    results = {}
    for entry in read_records(path):
        if (methods is None or entry["method"] in methods) and (seeds is None or entry["seed"] in seeds) \
                and (views is None or entry.get("views", "1") == views):
            results.setdefault(entry["method"], MethodResult(entry["method"])).add(entry["outcome"], entry["record"])
    order = [m for m in PICK_METHODS if m in results]
    return [results[m].summary() for m in order]


def paired_test(path, method_a: str, method_b: str, seeds=None, views: str | None = None) -> dict | None:
    """McNemar's exact test between two methods' picks of the same cells in an outcomes log (pairs matched by
    cell seed): the cells both, only a, only b and neither picked, and the two-sided p-value of the split of the
    discordant cells; None when no cell has both."""
    from scipy.stats import binomtest

    success = {}
    for entry in read_records(path):
        if entry["method"] in (method_a, method_b) and (seeds is None or entry["seed"] in seeds) \
                and (views is None or entry.get("views", "1") == views):
            success[entry["seed"], entry["method"]] = entry["outcome"] == "success"
    cells = sorted({seed for seed, _ in success if (seed, method_a) in success and (seed, method_b) in success})
    if not cells:
        return None
    pairs = [(success[seed, method_a], success[seed, method_b]) for seed in cells]
    only_a, only_b = sum(a and not b for a, b in pairs), sum(b and not a for a, b in pairs)
    p_value = binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
    return {"methods": [method_a, method_b], "cells": len(cells), "both": sum(a and b for a, b in pairs),
            "only_a": only_a, "only_b": only_b, "neither": sum(not a and not b for a, b in pairs),
            "p_value": float(p_value)}


def outcome_changes(log_a, log_b) -> tuple[int, list[tuple[int, str, str, str]]]:
    """Compare two outcomes logs pick by pick (matched by cell seed and method): the number of picks both hold,
    and those whose outcome differs as (seed, method, outcome in a, outcome in b)."""
    first = {(e["seed"], e["method"]): e["outcome"] for e in read_records(log_a)}
    second = {(e["seed"], e["method"]): e["outcome"] for e in read_records(log_b)}
    shared = sorted(set(first) & set(second))
    return len(shared), [(seed, method, first[seed, method], second[seed, method]) for seed, method in shared
                         if first[seed, method] != second[seed, method]]
