"""Benchmark: the multi-view fusion (grasp.tubes.locate) on the simulated cell's full source racks.

Each seeded world's source rack is rendered by the cell's ray-cast camera model at 640x480 from four fixed views
around it (0.36-0.38 m from the rack's top centre, azimuths -90, -20, -160 and 90 deg, elevations 55-60 deg),
with the oracle cues (mask and boundaries) and the sensor's raw depth. Every hole is located; against the truth
(the tubes' start poses): present, missed, phantoms in empty holes, the top errors and the time per rack. The
reference is the same code given only the first view.

Run: .venv/bin/python bench/multiview_cell.py [--seeds 7,11]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.machine_load import load_average  # noqa: E402
from calib.transforms import invert  # noqa: E402
from grasp.depth.cues import OracleCues  # noqa: E402
from grasp.depth.frames import RgbdFrame  # noqa: E402
from grasp.pick.layout import layout_from_mapping  # noqa: E402
from grasp.pick.more_views import look_at  # noqa: E402
from grasp.tubes.locate import ViewCues, locate_tubes  # noqa: E402
from grasp.tubes.multiview import View  # noqa: E402
from sim.cell.render import render_frame  # noqa: E402
from sim.cell.world import CAP_TOP_M, draw_world  # noqa: E402
from sim.tube_scenes import camera_intrinsics  # noqa: E402

VIEWS = (("a", -90, 60, 0.38), ("b", -20, 55, 0.36), ("c", -160, 55, 0.36), ("d", 90, 60, 0.38))


def rack_views(seed: int):
    """(world, layout, ViewCues of the four views, true tops by hole) of a seeded world."""
    world = draw_world(seed)
    layout = layout_from_mapping({rack.name: rack.describe() for rack in world.racks})
    intrinsics = camera_intrinsics((640, 480))
    poses = [(tube, world.start_pose(tube)) for tube in world.tubes]
    centre = world.source.T_base_rack[:3, 3]
    rng = np.random.default_rng(seed)
    cues = []
    for name, azimuth, elevation, distance in VIEWS:
        a, e = np.radians(azimuth), np.radians(elevation)
        T_base_cam = look_at(centre + distance * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]),
                             centre)
        frame = render_frame(world, poses, T_base_cam, intrinsics, rng)
        oracle = OracleCues().cues_for(RgbdFrame(name, frame.rgb, frame.depth_m, intrinsics, frame.truth))
        view = View(name, intrinsics, T_base_cam @ invert(world.T_ee_cam), world.T_ee_cam)
        cues.append(ViewCues.of(view, oracle, frame.depth_m))
    tops = {tuple(world.start_slots[tube.id][1:]): T[:3, 3] + T[:3, 2] * (tube.length_m + CAP_TOP_M * tube.capped)
            for tube, T in poses}
    return world, layout, cues, tops


def score(results, tops) -> dict:
    """Present, missed, phantoms and the present tubes' top errors (m: total, horizontal, vertical)."""
    errors, missed, phantoms = [], 0, 0
    for result in results:
        true_top = tops.get((result.row, result.col))
        if true_top is None:
            phantoms += result.present
        elif not result.present:
            missed += 1
        else:
            e = result.estimate.top_m - true_top
            errors.append((np.linalg.norm(e), np.linalg.norm(e[:2]), abs(e[2])))
    return {"present": len(errors), "missed": missed, "phantoms": phantoms, "errors": np.array(errors).reshape(-1, 3)}


def main() -> int:
    """Print one row per world and view set."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="7,11")
    args = parser.parse_args()
    print(f"load average before: {load_average()} on {os.cpu_count()} cores")
    print("| world | views | tubes | present | missed | phantoms | median top error | p95 | median horizontal / "
          "vertical | within 2 mm | s a rack |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for seed in (int(v) for v in args.seeds.split(",")):
        world, layout, cues, tops = rack_views(seed)
        times = {}
        for label, chosen in (("a (reference)", cues[:1]), ("abcd", cues)):
            clock = time.perf_counter()
            results = locate_tubes(chosen, layout.source)
            times[label] = time.perf_counter() - clock
            s = score(results, tops)
            e = 1000 * s["errors"]
            print(f"| seed {seed} | {label} | {len(tops)} | {s['present']} | {s['missed']} | {s['phantoms']} | "
                  f"{np.median(e[:, 0]):.2f} mm | {np.percentile(e[:, 0], 95):.1f} mm | {np.median(e[:, 1]):.2f} / "
                  f"{np.median(e[:, 2]):.2f} mm | {100 * np.mean(e[:, 0] < 2):.0f} % | {times[label]:.1f} |")
        print(f"  four views take {times['abcd'] / times['a (reference)']:.1f} x the time of one")
    print(f"load average after: {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
