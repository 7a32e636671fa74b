"""Our renders against a path-traced reference (Mitsuba 3), inside the visible liquid.

    pip install 'pourgen[pathtrace]'    # mitsuba; its LLVM variant needs libLLVM 19
    python bench/bench_pathtrace.py [--spp 256] [--frames 12,18,24]

A few frames of the synthetic pour (``pourgen.render.synthetic``: a cup tipping into a
bowl) are rendered three ways with the same meshes, camera, textures, environment (a
built-in map, its exposure and tone curve) and liquid IOR:

- ours: the full per-frame set of ``pourgen.render.renderer`` (screen-space refraction
  at the front and back surfaces, Fresnel reflection of the environment);
- the negative: ours without the liquid, what a liquid that bends no light would show;
- the reference: Mitsuba's path tracer with a real dielectric liquid (every refraction,
  reflection and internal bounce) and the same textured containers and table, lit
  only by the environment (global illumination: every shadow and interreflection).

The opaque surfaces are matt on both sides (our coats have no exact Mitsuba twin), so the
comparison measures the liquid's optics and our approximations of the light (harmonics,
one shadow-mapped key light, contact and cavity darkening), not a choice of gloss.

Inside the visible-liquid mask (our labels), the mean absolute error of ours and of the
negative against the reference (0-255, over RGB) goes into bench/results.json as
``render_vs_pathtraced_liquid_mae`` and ``negative_vs_pathtraced_liquid_mae``; the same
outside the liquid (where both are ours) says how far the rest of the scene agrees. The
reference is the mean of two halves traced with different seeds; half the error between
the halves estimates what its own noise adds to those figures (the sky a still pool
reflects is sampled by only the few paths that reflect, the noisiest part).
docs/render_vs_pathtraced.png shows the frames side by side. No test needs Mitsuba.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np  # noqa: E402
from results_io import record, results_path_from_args, skip  # noqa: E402

from pourgen.records import VISIBLE_LIQUID  # noqa: E402
from pourgen.render.camera import Camera, orbit_pose  # noqa: E402
from pourgen.render.environments import Environment, environment  # noqa: E402
from pourgen.render.lighting import tone_map  # noqa: E402
from pourgen.render.renderer import MATT, TABLE_HALF_SIZE_M, TABLE_TILE_M, LiquidShading, Renderer  # noqa: E402
from pourgen.render.scene import CONTAINER_CLASSES, SimulationScene  # noqa: E402
from pourgen.render.sequence import TEXTURE_TILES  # noqa: E402
from pourgen.render.synthetic import write_synthetic_simulation  # noqa: E402
from pourgen.render.textures import container_texture, table_texture  # noqa: E402
from pourgen.variants import VIEWPOINTS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURE = ROOT / "docs" / "render_vs_pathtraced.png"
FIGURE_SCALE = 0.66  # keeps the figure of six frames near 1.5 MB
WIDTH, HEIGHT = 400, 300
LIBLLVM = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"  # Debian's libllvm19
WATER_IOR = 1.33
WATER_F0 = ((WATER_IOR - 1.0) / (WATER_IOR + 1.0)) ** 2  # Schlick F0 of water: the physical reflectivity
ENV, ROTATION_DEG, VIEWPOINT, TEXTURE, TABLE = "courtyard", 200.0, 10, 3, 0
# Mitsuba's envmap looks a local direction up at (atan2(x, -z) / 2pi, acos(y) / pi); ours a
# world one at (atan2(y, x) / 2pi + 1/2, acos(z) / pi): local = (-y, z, x).
ENV_TO_MITSUBA = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def import_mitsuba():
    """Mitsuba with its LLVM variant (Debian's libLLVM 19 unless DRJIT_LIBLLVM_PATH says
    otherwise), or the scalar one. Skipped in one line (exit ``SKIP``, so ``make bench``
    passes) when Mitsuba is not installed, when neither libLLVM 19 nor DRJIT_LIBLLVM_PATH
    is there (drjit would abort on an older LLVM), or when no variant runs. Mitsuba is
    looked for first: a fresh setup has neither it nor libLLVM 19, and the reason to give
    is the missing extra."""
    if importlib.util.find_spec("mitsuba") is None:
        skip("Mitsuba 3 is not installed (make pathtrace installs it)")
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        if not Path(LIBLLVM).is_file():  # drjit would load Mesa's LLVM 15 and abort ("Cannot select")
            skip(f"needs Debian's libllvm19 ({LIBLLVM}) for Mitsuba's LLVM variant: "
                 "sudo apt-get install libllvm19 (or set DRJIT_LIBLLVM_PATH to a libLLVM >= 16)")
        os.environ["DRJIT_LIBLLVM_PATH"] = LIBLLVM
    try:
        import mitsuba as mi
    except ImportError:
        skip("Mitsuba 3 is not installed (make pathtrace installs it)")
    for variant in ("llvm_ad_rgb", "scalar_rgb"):
        try:
            mi.set_variant(variant)
            return mi, variant
        except Exception as exc:  # drjit raises plain exceptions when LLVM cannot load
            reason = exc
    skip(f"no Mitsuba variant runs here: {reason}")


def _write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray | None = None) -> str:
    """A binary PLY Mitsuba reads (positions, optional texture coordinates)."""
    v = np.asarray(vertices, "<f4")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")] + ([("u", "<f4"), ("v", "<f4")] if uv is not None else [])
    rows = np.zeros(len(v), dtype=fields)
    rows["x"], rows["y"], rows["z"] = v[:, 0], v[:, 1], v[:, 2]
    if uv is not None:
        rows["u"], rows["v"] = uv[:, 0], uv[:, 1]
    tris = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    tris["n"], tris["i"] = 3, faces
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(v)}"]
    header += [f"property float {name}" for name, _ in fields]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header", ""]
    path.write_bytes("\n".join(header).encode() + rows.tobytes() + tris.tobytes())
    return str(path)


def _bitmap_texture(mi, image: np.ndarray, scale: tuple[float, float]) -> dict:
    """An sRGB 8-bit image as a tiled Mitsuba texture; ``scale`` tiles per unit of uv."""
    return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(image)), "filter_type": "bilinear",
            "wrap_mode": "repeat", "to_uv": mi.ScalarTransform4f().scale([scale[0], scale[1], 1.0])}


def mitsuba_scene(mi, tmp: Path, camera: Camera, env: Environment, rotation_deg: float,
                  containers: dict[str, tuple], liquid, ior: float) -> dict:
    """The scene dict: our camera, the environment as an emitter (no other light), the
    containers (world meshes with our cylindrical texture coordinates), the table and the
    liquid as a dielectric."""
    eye, forward, up = camera.pose[:3, 3], -camera.pose[:3, 2], camera.pose[:3, 1]
    rot = np.array([[math.cos(math.radians(rotation_deg)), -math.sin(math.radians(rotation_deg)), 0.0],
                    [math.sin(math.radians(rotation_deg)), math.cos(math.radians(rotation_deg)), 0.0], [0, 0, 1.0]])
    env_to_world = np.eye(4)
    env_to_world[:3, :3] = rot @ ENV_TO_MITSUBA.T
    scene = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 16, "rr_depth": 8},
        "sensor": {"type": "perspective", "fov": camera.hfov_deg, "fov_axis": "x",
                   "to_world": mi.ScalarTransform4f().look_at(origin=eye.tolist(), target=(eye + forward).tolist(),
                                                              up=up.tolist()),
                   "film": {"type": "hdrfilm", "width": camera.width, "height": camera.height,
                            "rfilter": {"type": "box"}, "pixel_format": "rgb"}},
        "environment": {"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(env.radiance)),
                        "to_world": mi.ScalarTransform4f(env_to_world.tolist())},
    }
    for name, (mesh, pose, texture, tiles) in containers.items():
        body = mesh.vertices.astype(np.float64)
        # Our shader's wrap: u = atan2(y, x) / 2pi * tiles, v = -z * tiles per metre; Mitsuba
        # reads v = 0 at an image's top row as GL does, so the same (u, v) is the same texel.
        uv = np.stack([np.arctan2(body[:, 1], body[:, 0]) / (2 * math.pi), body[:, 2]], axis=1)
        world = body @ pose[:3, :3].T + pose[:3, 3]
        scene[name] = {"type": "ply", "filename": _write_ply(tmp / f"{name}.ply", world, mesh.faces, uv),
                       "face_normals": False,
                       "bsdf": {"type": "diffuse", "reflectance": _bitmap_texture(mi, texture, (tiles[0], -tiles[1]))}}
    table_tex = table_texture(TABLE)
    side = 2 * TABLE_HALF_SIZE_M
    corners = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float) * TABLE_HALF_SIZE_M
    table_ply = _write_ply(tmp / "table.ply", corners, np.array([[0, 1, 2], [0, 2, 3]]),
                           (corners[:, :2] + TABLE_HALF_SIZE_M) / side)
    table_bsdf = {"type": "diffuse", "reflectance": _bitmap_texture(mi, table_tex, (side / TABLE_TILE_M,) * 2)}
    scene["table"] = {"type": "ply", "filename": table_ply, "bsdf": table_bsdf}
    if liquid is not None and not liquid.empty:
        scene["liquid"] = {"type": "ply", "filename": _write_ply(tmp / "liquid.ply", liquid.vertices, liquid.faces),
                           "face_normals": False,
                           "bsdf": {"type": "dielectric", "int_ior": float(ior), "ext_ior": 1.0}}
    return scene


def mae(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    return float(np.abs(a.astype(np.float64) - b.astype(np.float64))[mask].mean())


def main() -> None:
    results, _, rest = results_path_from_args()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=256, help="path-traced samples per pixel (two halves)")
    parser.add_argument("--frames", default="8,12,16,20,24,28", help="frames of the 30-frame synthetic pour")
    parser.add_argument("--figure", type=Path, default=FIGURE)
    args = parser.parse_args(rest)
    frames = [int(k) for k in args.frames.split(",")]
    mi, variant = import_mitsuba()
    env = environment(ENV)
    rows, per_frame = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scene = SimulationScene(write_synthetic_simulation(tmp / "sim", frames=30))
        view = VIEWPOINTS[VIEWPOINT]
        camera = Camera(WIDTH, HEIGHT, 49.1, orbit_pose(scene.look_at_m(), view.azimuth_deg, view.pitch_deg,
                                                       view.distance_m))
        backdrop_m = scene.backdrop_distance_m(view.distance_m)
        renderer = Renderer(WIDTH, HEIGHT)
        textures = {}
        for name, mesh in scene.containers.items():
            textures[name] = container_texture(name, TEXTURE)
            renderer.set_container(name, mesh, textures[name], CONTAINER_CLASSES[name], TEXTURE_TILES, MATT)
        renderer.set_table(table_texture(TABLE), MATT)
        renderer.set_environment(env)
        renderer.set_backdrop_overlay(np.zeros((4, 4, 4), np.uint8))  # the environment alone behind
        renderer.set_light(ROTATION_DEG)
        shading = LiquidShading(WATER_IOR, WATER_F0, highlights=False)
        sums = {"ours": [], "negative": [], "ours_outside": [], "noise": []}
        for k in frames:
            poses, liquid = scene.frame_poses(k), scene.liquid(k)
            ours = renderer.render(camera, poses, liquid, shading, backdrop_m)
            negative = renderer.render(camera, poses, None, shading, backdrop_m)
            containers = {n: (m, np.asarray(poses[n], float), textures[n], TEXTURE_TILES)
                          for n, m in scene.containers.items()}
            started = time.perf_counter()
            mscene = mi.load_dict(mitsuba_scene(mi, tmp, camera, env, ROTATION_DEG, containers, liquid, WATER_IOR))
            halves = [np.asarray(mi.render(mscene, spp=args.spp // 2, seed=2 * k + i), np.float64)[..., :3]
                      for i in range(2)]
            seconds = time.perf_counter() - started

            def display(radiance):
                return np.rint(tone_map(radiance, env.exposure) * 255.0).astype(np.uint8)

            reference = display((halves[0] + halves[1]) / 2.0)
            mask = ours.labels[..., 3] == VISIBLE_LIQUID
            outside = ~mask & (ours.labels[..., 2] == 0)
            figures = (mae(ours.rgb, reference, mask), mae(negative.rgb, reference, mask),
                       mae(ours.rgb, reference, outside), mae(display(halves[0]), display(halves[1]), mask) / 2.0)
            for key, value in zip(sums, figures):
                sums[key].append((value, int(mask.sum()) if key != "ours_outside" else int(outside.sum())))
            per_frame.append((k, int(mask.sum()), *figures[:3], seconds))
            print(f"frame {k}: {mask.sum()} liquid pixels, MAE ours {figures[0]:.1f}, negative {figures[1]:.1f}, "
                  f"ours outside the liquid {figures[2]:.1f}, the reference's noise about {figures[3]:.1f} (0-255); "
                  f"path-traced in {seconds:.0f} s")
            rows.append((ours.rgb, reference, negative.rgb, mask))
        renderer.release()

    def weighted(key: str) -> float:
        values = np.array(sums[key], float)
        return float((values[:, 0] * values[:, 1]).sum() / values[:, 1].sum())

    ours_mae, negative_mae, outside_mae = weighted("ours"), weighted("negative"), weighted("ours_outside")
    noise_mae = weighted("noise")
    print(f"inside the visible liquid, over {len(frames)} frames: ours {ours_mae:.1f}, negative {negative_mae:.1f} "
          f"(ratio {ours_mae / negative_mae:.2f}); outside it ours {outside_mae:.1f}; the reference's own noise "
          f"about {noise_mae:.1f}")
    where = (f"{len(frames)} frames of the synthetic pour at {WIDTH}x{HEIGHT}, environment {ENV} turned "
             f"{ROTATION_DEG:g} deg, water IOR {WATER_IOR}, against Mitsuba {mi.__version__} {variant} path tracing "
             f"({args.spp} spp in two halves, dielectric liquid, max depth 16)")
    record(results, {
        "render_vs_pathtraced_liquid_mae": (ours_mae, "0-255 MAE",
                                            f"inside the visible-liquid mask; {where}; the negative scores "
                                            f"{negative_mae:.1f}, the rest of the image {outside_mae:.1f}; the "
                                            f"reference's own noise adds about {noise_mae:.1f}"),
        "negative_vs_pathtraced_liquid_mae": (negative_mae, "0-255 MAE", "the same frames rendered without "
                                              f"liquid, inside the same mask; {where}"),
    })
    write_figure(args.figure, rows, per_frame)


def write_figure(path: Path, rows, per_frame) -> None:
    """Per frame: ours, the path-traced reference, the negative, each with the liquid's outline."""
    import cv2

    from pourgen.records.media import write_png

    def outlined(img, mask):
        edge = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
        out = img.copy()
        out[edge] = (255, 40, 200)
        return out

    lines = []
    for (ours, reference, negative, mask), (k, _n, ours_mae, neg_mae, _out, _s) in zip(rows, per_frame):
        tiles = []
        for img, label in ((ours, f"ours  MAE {ours_mae:.1f}"), (reference, "path-traced (Mitsuba)"),
                           (negative, f"negative  MAE {neg_mae:.1f}")):
            tile = outlined(img, mask)
            cv2.putText(tile, f"frame {k}: {label}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                        cv2.LINE_AA)
            tiles += [tile, np.full((ours.shape[0], 4, 3), 255, np.uint8)]
        lines += [np.hstack(tiles[:-1]), np.full((4, 3 * ours.shape[1] + 8, 3), 255, np.uint8)]
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet = np.vstack(lines[:-1])
    write_png(path, cv2.resize(sheet, None, fx=FIGURE_SCALE, fy=FIGURE_SCALE, interpolation=cv2.INTER_AREA))
    print(f"figure: {path}")


if __name__ == "__main__":
    main()
