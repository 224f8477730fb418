"""`grasp render-scenes --views K`: rack scenes seen from K eye-in-hand poses (each view a ClearGrasp frame, the
world-frame truth in P-scene.yaml, written last), view 0 the single-view frame, resuming per scene; and
`--denoise`. Tiny images and 2 samples per pixel: the path tracer is slow."""

import numpy as np
import pytest
import yaml

from conftest import assert_clean_input_error, run_cli
from grasp.depth.camera import read_intrinsics
from grasp.depth.dataset import INTRINSICS_FILE, open_dataset
from grasp.pick.layout import layout_from_mapping
from sim.photoreal.dataset import RACKS_ONLY, render_scenes
from sim.photoreal.render import render_linear
from sim.photoreal.scene import draw_scene
from sim.tube_scenes import camera_intrinsics

SIZE = (64, 48)
SEED, INDEX, VIEWS = 5, 1, 3
FRAME_SUFFIXES = ("-transparent-rgb-img.jpg", "-transparent-depth-img.exr", "-opaque-depth-img.exr",
                  "-normals.exr", "-mask.png", "-outlines.png", "-tubes.yaml")


@pytest.fixture(scope="module")
def multiview(tmp_path_factory):
    out = tmp_path_factory.mktemp("views")
    proc = run_cli("render-scenes", "--out", out, "--count", 1, "--start", INDEX, "--seed", SEED, "--spp", 2,
                   "--size", "x".join(map(str, SIZE)), "--views", VIEWS, script="grasp")
    assert proc.returncode == 0, proc.stderr
    return out, yaml.safe_load((out / f"{INDEX:09d}-scene.yaml").read_text())


def _read(path):
    return yaml.safe_load(path.read_text())


def test_each_view_is_a_frame_and_the_scene_file_comes_last(multiview):
    out, scene = multiview
    prefixes = [f"{INDEX:09d}-v{k}" for k in range(VIEWS)]
    assert [view["prefix"] for view in scene["views"]] == prefixes
    assert [f.prefix for f in open_dataset(out).frames] == prefixes
    view_files = [out / (prefix + suffix) for prefix in prefixes for suffix in FRAME_SUFFIXES]
    assert all(path.is_file() for path in view_files)
    scene_written = (out / f"{INDEX:09d}-scene.yaml").stat().st_mtime_ns
    assert scene_written >= max(path.stat().st_mtime_ns for path in view_files)
    assert (scene["seed"], scene["index"], scene["kind"], scene["spp"]) == (SEED, INDEX, "rack", 2)
    tops_world = np.array([tube["top_centre_m"] + [1.0] for tube in scene["tubes"]])
    for view in scene["views"]:
        frame = _read(out / (view["prefix"] + "-tubes.yaml"))
        assert frame["T_world_cam"] == view["T_world_cam"]
        tops_cam = tops_world @ np.linalg.inv(np.array(view["T_world_cam"])).T
        assert np.allclose([t["top_centre_cam_m"] for t in frame["tubes"]], tops_cam[:, :3], atol=2e-6)


def test_view_0_is_the_single_view_frame(multiview, tmp_path):
    out, _ = multiview
    assert render_scenes(tmp_path, 1, SEED, size_px=SIZE, spp=2, start=INDEX, mix=RACKS_ONLY) == [f"{INDEX:09d}"]
    single, view0 = tmp_path / f"{INDEX:09d}", out / f"{INDEX:09d}-v0"
    assert _read(view0.with_name(view0.name + "-tubes.yaml")) == _read(single.with_name(single.name + "-tubes.yaml"))
    for suffix in ("-transparent-rgb-img.jpg", "-transparent-depth-img.exr"):
        assert view0.with_name(view0.name + suffix).read_bytes() == single.with_name(single.name + suffix).read_bytes()


def test_views_are_spread_around_and_all_look_at_the_rack(multiview):
    out, scene = multiview
    intrinsics = read_intrinsics(out / INTRINSICS_FILE)
    poses = [np.array(view["T_world_cam"]) for view in scene["views"]]
    rack_centre = np.array(scene["rack"]["T_base_rack"])[:, 3]
    target = np.array(scene["target_m"])
    assert np.linalg.norm(target - rack_centre[:3]) < 0.1
    azimuths = []
    for k, T_world_cam in enumerate(poses):
        centre_cam = (np.linalg.inv(T_world_cam) @ rack_centre)[:3]
        assert 0.1 < centre_cam[2] < 0.6
        u = intrinsics.fx * centre_cam[0] / centre_cam[2] + intrinsics.cx
        v = intrinsics.fy * centre_cam[1] / centre_cam[2] + intrinsics.cy
        assert 0 <= u < SIZE[0] and 0 <= v < SIZE[1], (u, v)
        offset = T_world_cam[:3, 3] - target
        assert np.allclose(T_world_cam[:3, 2], -offset / np.linalg.norm(offset), atol=1e-6)  # looks at the target
        if k > 0:
            assert 0.30 - 1e-6 <= np.linalg.norm(offset) <= 0.40 + 1e-6
            assert 10 - 1e-4 <= np.degrees(np.arccos(offset[2] / np.linalg.norm(offset))) <= 40 + 1e-4
        azimuths.append(np.arctan2(offset[1], offset[0]))
    for i in range(VIEWS):
        for j in range(i):
            assert abs(np.angle(np.exp(1j * (azimuths[i] - azimuths[j])))) >= np.radians(60) - 1e-6


def test_the_rack_parses_as_a_layout_and_every_tube_stands_in_its_hole(multiview):
    _, scene = multiview
    rack = layout_from_mapping({"source": scene["rack"], "destination": scene["rack"]}).source
    truth = draw_scene(np.random.default_rng([SEED, INDEX]), RACKS_ONLY)
    walls = {part.name: part.mesh.vertices for part in truth.parts if part.name.startswith("hole")}
    up = rack.T_base_rack[:3, 2]
    for r in range(rack.rows):
        for c in range(rack.cols):  # the layout's slots are where the scene's hole walls are
            wall = walls[f"hole{r * rack.cols + c}"]
            opening = wall[wall @ up > rack.top_z - 1e-6]
            assert np.allclose(opening.mean(axis=0), rack.slot_top(r, c), atol=2e-4)
            assert np.isclose((wall @ up).min(), rack.top_z - rack.depth_m, atol=1e-6)
    assert scene["tubes"] and len(scene["tubes"]) + len(scene["empty_holes"]) == rack.rows * rack.cols
    for tube, drawn in zip(scene["tubes"], truth.tubes):
        slot = rack.slot_top(*tube["hole"])
        foot, axis = np.array(tube["foot_m"]), np.array(tube["axis"])
        room = rack.hole_radius_m - tube["radius_m"]
        below = (slot - foot) @ up
        assert 0 < below <= rack.depth_m
        assert np.linalg.norm((foot - slot) - ((foot - slot) @ up) * up) <= room + 1e-6
        at_top_face = foot + axis * below / (axis @ up)
        assert np.linalg.norm(at_top_face - slot) <= room + 1e-6
        assert rack.tube_radius_range_m[0] <= tube["radius_m"] <= rack.tube_radius_range_m[1]
        assert np.allclose(tube["top_centre_m"], drawn.top_centre, atol=1e-6) and tube["hole"] == list(drawn.hole)
    glass = {part.tube: part.mesh.vertices for part in truth.parts if part.name.startswith("tube")}
    for index, tube in enumerate(scene["tubes"]):  # the foot is the bottom of the drawn glass
        axis = np.array(tube["axis"])
        lowest = glass[index][np.argmin(glass[index] @ axis)]
        assert np.linalg.norm(lowest - np.array(tube["foot_m"])) < 1e-4


def test_a_second_run_writes_nothing(multiview):
    out, _ = multiview
    before = {path.name: path.stat().st_mtime_ns for path in out.iterdir() if path.name != INTRINSICS_FILE}
    assert render_scenes(out, 1, SEED, size_px=SIZE, spp=2, start=INDEX, views=VIEWS) == []
    assert {path.name: path.stat().st_mtime_ns for path in out.iterdir() if path.name != INTRINSICS_FILE} == before


def test_denoised_frames_say_so_and_are_closer_to_the_converged_image(tmp_path):
    plain, denoised = tmp_path / "plain", tmp_path / "denoised"
    render_scenes(plain, 1, SEED, size_px=SIZE, spp=2, mix=RACKS_ONLY)
    render_scenes(denoised, 1, SEED, size_px=SIZE, spp=2, mix=RACKS_ONLY, denoise=True)
    assert _read(denoised / "000000000-tubes.yaml")["denoised"] is True
    assert "denoised" not in _read(plain / "000000000-tubes.yaml")
    rgb = "000000000-transparent-rgb-img.jpg"
    assert (denoised / rgb).read_bytes() != (plain / rgb).read_bytes()

    scene = draw_scene(np.random.default_rng([SEED, 0]), RACKS_ONLY)
    intrinsics = camera_intrinsics(SIZE)
    converged = render_linear(scene, intrinsics, spp=256, seed=7)
    noisy = render_linear(scene, intrinsics, spp=2, seed=3)
    cleaned = render_linear(scene, intrinsics, spp=2, seed=3, denoise=True)
    error = {name: np.sqrt(np.mean((image - converged) ** 2)) for name, image in (("noisy", noisy),
                                                                                   ("cleaned", cleaned))}
    assert error["cleaned"] < 0.7 * error["noisy"], error


def test_bad_view_counts_and_mixes_without_racks_are_refused(tmp_path):
    assert_clean_input_error(run_cli("render-scenes", "--out", tmp_path / "a", "--views", 0, script="grasp"),
                             "--views")
    proc = run_cli("render-scenes", "--out", tmp_path / "b", "--views", 2, "--mix", "0,1,0", script="grasp")
    assert_clean_input_error(proc, "--views 2", "rack", "--mix 0,1,0")
    assert not (tmp_path / "b").exists()
