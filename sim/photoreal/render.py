"""The colour image of a photoreal scene: a Mitsuba 3 path tracer (llvm_ad_rgb when an LLVM library is found,
else scalar_rgb) with the glass as a smooth or slightly rough dielectric, then the look of a D435i colour camera
(optics blur, shot and read noise, gamma, JPEG in the writer).

Denoised renders (Intel Open Image Denoise, pyoidn) are path-traced with a box pixel filter, whose pixels' noise is
independent as the denoiser expects (behind the default Gaussian filter it takes the correlated noise for detail and
leaves it), and denoised with the albedo and shading normal of the first hit as guides, rendered by Mitsuba's aov
integrator on the same loaded scene; guides and denoiser add 0.3-0.5 s to a 320x240 frame. Without the guides the
denoiser smooths the glass's thin rim highlights away.

Mitsuba's camera looks along +z with +y up, so its frame is the OpenCV camera frame turned half a turn about z, and
its principal-point offsets count the other way round: offset = (W/2 - cx - 0.5) / W (OpenCV pixel centres are at
integer coordinates, Mitsuba's at +0.5; tests/test_photoreal_render.py checks a rendered ball against K).
"""

from __future__ import annotations

import glob
import os

import cv2
import numpy as np

from calib.errors import InputError
from grasp.depth.camera import Intrinsics
from sim.photoreal.scene import PhotorealScene

LLVM_CANDIDATES = ("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1", "/usr/lib/llvm-19/lib/libLLVM.so.19.1",
                   "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
OPENCV_TO_MITSUBA = np.diag([-1.0, -1.0, 1.0, 1.0])
GUIDES_INTEGRATOR = {"type": "aov", "aovs": "albedo:albedo,normal:sh_normal"}  # the denoiser's guide images


def load_mitsuba(threads: int | None = None):
    """Import Mitsuba 3 with the fastest variant this machine runs; threads caps Dr.Jit's worker pool."""
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        found = [path for path in LLVM_CANDIDATES if os.path.exists(path)] + glob.glob("/usr/lib/llvm-1[5-9]/lib/"
                                                                                     "libLLVM*.so*")
        if found:
            os.environ["DRJIT_LIBLLVM_PATH"] = found[0]
    try:
        import drjit as dr
        import mitsuba as mi
    except ImportError as error:
        raise RuntimeError("the photoreal renderer needs Mitsuba 3: pip install '.[render]'") from error
    try:
        mi.set_variant("llvm_ad_rgb")
    except (ImportError, AttributeError, RuntimeError):
        mi.set_variant("scalar_rgb")
    if threads:
        dr.set_thread_count(threads)
    return mi


def _bsdf(mi, material: dict) -> dict:
    """Mitsuba's BSDF for one of the scene's materials."""
    kind = material["kind"]
    if kind == "glass":
        if material["roughness"] > 0:
            return {"type": "roughdielectric", "int_ior": material["ior"], "alpha": material["roughness"]}
        return {"type": "dielectric", "int_ior": material["ior"]}
    if kind == "liquid":
        return {"type": "dielectric", "int_ior": material["ior"],
                "specular_transmittance": {"type": "rgb", "value": material["tint"]}}
    if kind == "plastic":
        return {"type": "roughplastic", "alpha": material["roughness"],
                "diffuse_reflectance": {"type": "rgb", "value": material["colour"]}}
    if "texture" in material:
        bitmap = mi.Bitmap(np.ascontiguousarray(material["texture"], dtype=np.float32))
        return {"type": "diffuse", "reflectance": {"type": "bitmap", "bitmap": bitmap, "raw": False}}
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": material["colour"]}}


def _mesh(mi, part) -> "mi.Mesh":
    """A Mitsuba mesh of one part with its BSDF."""
    mesh = part.mesh
    has_uv = mesh.uv is not None
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(_bsdf(mi, part.material))
    shape = mi.Mesh(part.name, len(mesh.vertices), len(mesh.faces), props, has_vertex_normals=True,
                    has_vertex_texcoords=has_uv)
    params = mi.traverse(shape)
    params["vertex_positions"] = np.ravel(mesh.vertices).astype(np.float32)
    params["faces"] = np.ravel(mesh.faces).astype(np.uint32)
    params["vertex_normals"] = np.ravel(mesh.normals).astype(np.float32)
    if has_uv:
        params["vertex_texcoords"] = np.ravel(mesh.uv).astype(np.float32)
    params.update()
    return shape


def scene_dict(mi, scene: PhotorealScene, intrinsics: Intrinsics, spp: int, max_depth: int = 14,
               pixel_filter: str = "gaussian") -> dict:
    """The Mitsuba scene description of a photoreal scene seen through `intrinsics` (pixel_filter: the film's
    reconstruction filter, 'gaussian' or 'box')."""
    width, height = intrinsics.width_px, intrinsics.height_px
    description = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth},
        "sensor": {"type": "perspective", "fov_axis": "x",
                   "fov": float(np.degrees(2 * np.arctan(width / (2 * intrinsics.fx)))),
                   "principal_point_offset_x": float((width / 2 - intrinsics.cx - 0.5) / width),
                   "principal_point_offset_y": float((height / 2 - intrinsics.cy - 0.5) / height),
                   "near_clip": 0.01, "far_clip": 20.0,
                   "to_world": mi.ScalarTransform4f(scene.T_world_cam @ OPENCV_TO_MITSUBA),
                   "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": pixel_filter},
                            "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "environment": {"type": "envmap", "scale": scene.lighting.environment_scale,
                        "bitmap": mi.Bitmap(np.ascontiguousarray(scene.lighting.environment))},
    }
    for k, (to_world, radiance) in enumerate(scene.lighting.lights):
        description[f"light{k}"] = {"type": "rectangle", "to_world": mi.ScalarTransform4f(to_world),
                                    "emitter": {"type": "area", "radiance": {"type": "rgb", "value": radiance}}}
    for k, part in enumerate(scene.parts):
        description[f"shape{k}"] = _mesh(mi, part)
    return description


def load_denoiser():
    """Import pyoidn (Intel Open Image Denoise); InputError naming the extra when it is not installed."""
    try:
        import pyoidn
    except ImportError:
        raise InputError("denoising needs Open Image Denoise: pip install '.[render]' (pyoidn)") from None
    return pyoidn


def render_linear(scene: PhotorealScene, intrinsics: Intrinsics, spp: int = 32, seed: int = 0,
                  threads: int | None = None, denoise: bool = False) -> np.ndarray:
    """The path-traced image (H x W x 3 linear RGB float32); with denoise, box-filtered and denoised by Open Image
    Denoise guided by the first hit's albedo and normal (see the module docstring)."""
    mi = load_mitsuba(threads)
    loaded = mi.load_dict(scene_dict(mi, scene, intrinsics, spp, pixel_filter="box" if denoise else "gaussian"))
    colour = np.array(mi.render(loaded, seed=seed), dtype=np.float32)[..., :3]
    if not denoise:
        return colour
    guides = np.array(mi.render(loaded, seed=seed, integrator=mi.load_dict(GUIDES_INTEGRATOR)), dtype=np.float32)
    albedo = np.ascontiguousarray(np.clip(guides[..., :3], 0, 1))
    normal = np.ascontiguousarray(guides[..., 3:6])
    return load_denoiser().denoise(colour, albedo, normal, hdr=True, quality="high").astype(np.float32)


def camera_look(linear: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A D435i colour frame from linear radiance: random exposure, optics blur, shot and read noise, sRGB gamma,
    8 bits (RGB uint8)."""
    exposure = rng.uniform(0.7, 1.4) / max(float(np.percentile(linear, 97)), 1e-3)
    image = np.clip(linear * exposure, 0, None)
    image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.4, 0.9))
    shot = rng.uniform(0.002, 0.01)
    image = image + rng.standard_normal(image.shape).astype(np.float32) * np.sqrt(shot * image + 1e-6)
    image = image + rng.normal(0, rng.uniform(0.002, 0.008), image.shape)
    srgb = np.where(image <= 0.0031308, 12.92 * image, 1.055 * np.power(np.clip(image, 0.0031308, None), 1 / 2.4)
                    - 0.055)
    return (np.clip(srgb, 0, 1) * 255 + 0.5).astype(np.uint8)
