"""Our renders against a path-traced reference (Mitsuba 3), inside the visible liquid.

    pip install 'pourgen[pathtrace]'    # mitsuba; its LLVM variant needs libLLVM 19
    python bench/bench_pathtrace.py [--spp 256] [--frames 12,18,24] [--liquids water,milk]
                                    [--environments courtyard,studio]

A few frames of the synthetic pour (``pourgen.render.synthetic``: a cup tipping into a
bowl) are rendered three ways with the same meshes, camera, textures, environment (a
built-in map, its exposure and tone curve) and liquid optics:

- ours: the full per-frame set of ``pourgen.render.renderer`` (screen-space refraction
  at the front and back surfaces, Fresnel reflection of the environment, and for a
  coloured or turbid liquid the medium of ``pourgen.render.medium``);
- the negative: ours without the liquid, what a liquid that bends no light would show;
- the reference: Mitsuba's volumetric path tracer with a real dielectric liquid (every
  refraction, reflection and internal bounce) filled with a homogeneous medium of the
  liquid's coefficients (``pourgen.liquids``: sigma_t = sigma_a + sigma_s', albedo
  sigma_s' / sigma_t per RGB channel in 1/m, isotropic phase, the scene in metres), and
  the same textured containers and table, lit only by the environment (global
  illumination: every shadow and interreflection).

The liquids are clear water (IOR 1.33, no medium: the figures this check began with), a
tinted one (apple juice), a dark one (coffee) and a turbid one (milk); the environments
the courtyard and the studio (indoors, softboxes in a dark room: light of another character).

The opaque surfaces are matt on both sides (our coats have no exact Mitsuba twin), so the
comparison measures the liquid's optics and our approximations of the light (harmonics,
one shadow-mapped key light, contact and cavity darkening), not a choice of gloss.

Inside the visible-liquid mask (our labels), the mean absolute error of ours and of the
negative against the reference (0-255, over RGB), weighted by the liquid's pixels over
the frames, goes into bench/results.json per liquid and environment as
``pathtraced_<liquid>_<environment>_{ours,negative,noise}_mae`` (the per-frame figures in
the first one's baseline); water in the courtyard keeps its first names,
``render_vs_pathtraced_liquid_mae`` and ``negative_vs_pathtraced_liquid_mae``. The same
outside the liquid (where both are ours) says how far the rest of the scene agrees. The
reference is the mean of two halves traced with different seeds; half the error between
the halves estimates what its own noise adds to those figures (the sky a still pool
reflects is sampled by only the few paths that reflect, the noisiest part).
docs/render_vs_pathtraced.png shows water's frames in the courtyard side by side,
docs/render_vs_pathtraced_liquids.png one frame of every liquid in every environment.
No test needs Mitsuba.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np  # noqa: E402
from results_io import record, results_path_from_args, skip  # noqa: E402

from pourgen.errors import UserError  # noqa: E402
from pourgen.liquids import get_liquid  # noqa: E402
from pourgen.records import VISIBLE_LIQUID  # noqa: E402
from pourgen.render.camera import Camera, orbit_pose  # noqa: E402
from pourgen.render.environments import Environment, environment  # noqa: E402
from pourgen.render.lighting import tone_map  # noqa: E402
from pourgen.render.medium import extinction_per_m, has_medium, scattering_albedo  # noqa: E402
from pourgen.render.renderer import MATT, TABLE_HALF_SIZE_M, TABLE_TILE_M, LiquidShading, Renderer  # noqa: E402
from pourgen.render.scene import CONTAINER_CLASSES, SimulationScene  # noqa: E402
from pourgen.render.sequence import TEXTURE_TILES  # noqa: E402
from pourgen.render.synthetic import write_synthetic_simulation  # noqa: E402
from pourgen.render.textures import container_texture, table_texture  # noqa: E402
from pourgen.variants import VIEWPOINTS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURE = ROOT / "docs" / "render_vs_pathtraced.png"
LIQUIDS_FIGURE = ROOT / "docs" / "render_vs_pathtraced_liquids.png"
FIGURE_SCALE = 0.66  # keeps the figure of six frames near 1.5 MB
LIQUIDS_FIGURE_SCALE, LIQUIDS_ROW_PX = 1.0, 120  # eight rows of crops around the pool
LIQUIDS_FIGURE_FRAME = 24  # the full pool: the liquid's own colour over the most pixels
WIDTH, HEIGHT = 400, 300
LIBLLVM = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"  # Debian's libllvm19
WATER_IOR = 1.33
LIQUIDS = ("water", "apple_juice", "coffee", "milk")  # clear, tinted, dark, turbid
# Each environment with the turn about world z it is seen at (the courtyard: its low sun
# at the camera's right, the building behind the scene). The sunset: an open waterfront,
# the sun on the horizon and a clear sky, the most even light of the built-in maps (8 % of
# its light from its brightest 0.1 sr; the courtyard's 19 %). The studio (a dark room lit
# by softboxes, 87 % of its light from 0.1 sr) is traced on request only: a dielectric
# surface blocks the path tracer's light sampling, so light reaches what lies in or under
# the liquid only along paths that leave it and meet a softbox by chance, and its
# reference stays fireflies at any affordable number of samples (the interior's lamps,
# 0.001 sr, the more so).
ENVIRONMENTS = {"courtyard": 200.0, "sunset": 0.0, "studio": 0.0}
DEFAULT_ENVIRONMENTS = ("courtyard", "sunset")
FIRST = ("water", "courtyard")  # the case the check began with, under its first names
VIEWPOINT, TEXTURE, TABLE = 10, 3, 0
# Surfaces only: a ray through clear liquid meets a few of them. In milk (albedo 0.999) the
# light that leaves scatters hundreds of times first; paths cut shorter would darken it.
# (milk at 512 is within 1 % of 4096 inside the pool, 64 leaves 6 % out).
MAX_DEPTH, MAX_DEPTH_SCATTERING = 16, 512
# Russian roulette from this depth on; in a turbid medium (albedo over TURBID_ALBEDO: milk)
# not before the depth cap, since it would end most paths early and leave the few it
# keeps carrying the light as rare fireflies (coffee's paths lose their weight in a few
# events, and the roulette ends them).
RR_DEPTH = 8
TURBID_ALBEDO = 0.5
# A path in milk costs some ten times one through a clear liquid: milk is traced
# with this share of the samples (its noise figure says what that leaves).
TURBID_SPP_SHARE = 0.25
# Water in the courtyard is traced whole (its figures cover the rest of the image too);
# the other cases only over the box around the liquid, this many pixels wider.
CROP_MARGIN_PX = 8
# The liquid's vertices this near a container's surface are moved this far behind it
# (touching_walls): water lies against its bowl, with no film of air between.
CONTACT_GAP_M = 0.003
CONTACT_DEPTH_M = 0.0005
# Mitsuba's envmap looks a local direction up at (atan2(x, -z) / 2pi, acos(y) / pi); ours a
# world one at (atan2(y, x) / 2pi + 1/2, acos(z) / pi): local = (-y, z, x).
ENV_TO_MITSUBA = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class Optics:
    """What both renderers take of a liquid: its IOR and its absorption and reduced
    scattering coefficients per RGB channel, 1/m."""

    name: str
    ior: float
    absorption_per_m: tuple[float, float, float]
    scattering_per_m: tuple[float, float, float]

    @property
    def shading(self) -> LiquidShading:
        """Ours: Schlick F0 of the IOR (the physical reflectivity), no highlights (the
        reference has no light but the map)."""
        f0 = ((self.ior - 1.0) / (self.ior + 1.0)) ** 2
        return LiquidShading(self.ior, f0, False, self.absorption_per_m, self.scattering_per_m)

    @property
    def scatters(self) -> bool:
        return any(s > 0.0 for s in self.scattering_per_m)

    @property
    def albedo(self) -> np.ndarray:
        """The single-scattering albedo sigma_s' / sigma_t per channel (3,), 0 where clear."""
        return scattering_albedo(self.absorption_per_m, self.scattering_per_m)

    @property
    def turbid(self) -> bool:
        """Whether it scatters more than it absorbs (:data:`TURBID_ALBEDO`)."""
        return bool(self.albedo.max() > TURBID_ALBEDO)


def liquid_optics(name: str) -> Optics:
    """Water as this check began with it (IOR 1.33, clear: its absorption takes under 2 %
    of red over a pool's 5 cm); any other liquid as :data:`pourgen.liquids.LIQUIDS` has it."""
    if name == "water":
        return Optics(name, WATER_IOR, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    liquid = get_liquid(name, "--liquids")
    return Optics(name, liquid.ior, liquid.absorption_per_m, liquid.scattering_per_m)


def medium_dict(optics: Optics) -> dict | None:
    """Mitsuba's homogeneous medium of ``optics`` (None: clear): sigma_t and albedo per
    RGB channel, isotropic phase, as the reduced scattering coefficient stands for
    (similarity: sigma_s (1 - g) with g = 0). The scene is in metres, so sigma_t is in
    1/m; Mitsuba takes an RGB value in [0, 1], so it gets sigma_t over its largest channel
    and that largest channel as the medium's ``scale``."""
    if not has_medium(optics.absorption_per_m, optics.scattering_per_m):
        return None
    sigma_t = extinction_per_m(optics.absorption_per_m, optics.scattering_per_m)
    albedo = optics.albedo
    scale = float(sigma_t.max())
    return {"type": "homogeneous", "scale": scale, "phase": {"type": "isotropic"},
            "sigma_t": {"type": "rgb", "value": [float(v) / scale for v in sigma_t]},
            "albedo": {"type": "rgb", "value": [float(v) for v in albedo]}}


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


def touching_walls(liquid, solids: list) -> object:
    """``liquid`` (a MeshData) with every vertex that lies in front of a container's
    surface by less than :data:`CONTACT_GAP_M` moved just behind it (``CONTACT_DEPTH_M``).
    The marched surface stops short of the walls it lies against (the synthetic pool's
    bottom 1-2 mm above the bowl), and for the path tracer a film of air under water is
    real: light meeting it beyond the critical angle is reflected whole, so the floor
    would read darker and the pool brighter than water in contact with its bowl. Our
    renderer reads the surfaces behind the liquid on screen and is untouched by a gap.
    ``solids``: world-frame trimesh meshes of the containers."""
    import trimesh

    from pourgen.render.meshes import mesh_from_arrays

    v = np.asarray(liquid.vertices, np.float64).copy()
    for solid in solids:
        closest, distance, tri = trimesh.proximity.closest_point_naive(solid, v)
        normal = solid.face_normals[tri]
        in_front = np.einsum("ij,ij->i", v - closest, normal) > 0.0
        near = in_front & (distance < CONTACT_GAP_M)
        v[near] = closest[near] - normal[near] * CONTACT_DEPTH_M
    return mesh_from_arrays(v.astype(np.float32), liquid.faces, liquid.closed)


def world_trimesh(mesh, pose) -> object:
    """A container's body-frame MeshData at ``pose`` as a world-frame trimesh mesh."""
    import trimesh

    pose = np.asarray(pose, np.float64)
    return trimesh.Trimesh(np.asarray(mesh.vertices, np.float64) @ pose[:3, :3].T + pose[:3, 3], mesh.faces,
                           process=False)


def cylindrical_uv(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Our shader's wrap of a container's texture as per-vertex coordinates a path tracer
    interpolates over each triangle: (vertices, faces, uv). Our shader takes u = atan2(y,
    x) / 2pi, v = z (body metres, then tiled) at each fragment. Shared vertices give the
    same wherever u is smooth across a face; two kinds of face get corners of their own
    (copies of their vertices) so that interpolating them gives ours too: one across the
    seam, where u would run back through the whole texture (its u unwrapped to one side),
    and one touching the axis (a bowl floor's centre vertex, atan2(0, 0) = 0), where u
    would spread from 0 outwards, rings where we draw spokes (that corner takes the mean
    u of the other two). Mitsuba reads v = 0 at an image's top row as GL does, so the same
    (u, v) is the same texel."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    u_vertex = np.arctan2(v[:, 1], v[:, 0]) / (2 * math.pi)
    u = u_vertex[f]  # (F, 3)
    on_axis = np.hypot(v[:, 0], v[:, 1])[f] < 1e-9
    seam = u.max(axis=1) - u.min(axis=1) > 0.5
    own = seam | on_axis.any(axis=1)
    u = np.where(seam[:, None] & (u < 0.0), u + 1.0, u)
    off = ~on_axis
    mean_u = (u * off).sum(axis=1, keepdims=True) / np.maximum(off.sum(axis=1, keepdims=True), 1)
    u = np.where(on_axis, mean_u, u)
    copies = f[own].reshape(-1)
    out_v = np.concatenate([v, v[copies]])
    out_uv = np.concatenate([np.stack([u_vertex, v[:, 2]], axis=1),
                             np.stack([u[own].reshape(-1), v[copies, 2]], axis=1)])
    out_f = f.copy()
    out_f[own] = len(v) + np.arange(3 * int(own.sum())).reshape(-1, 3)
    return out_v, out_f, out_uv


def _bitmap_texture(mi, image: np.ndarray, scale: tuple[float, float]) -> dict:
    """An sRGB 8-bit image as a tiled Mitsuba texture; ``scale`` tiles per unit of uv."""
    return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(image)), "filter_type": "bilinear",
            "wrap_mode": "repeat", "to_uv": mi.ScalarTransform4f().scale([scale[0], scale[1], 1.0])}


def mitsuba_scene(mi, tmp: Path, camera: Camera, env: Environment, rotation_deg: float,
                  containers: dict[str, tuple], liquid, optics: Optics, crop: tuple | None = None) -> dict:
    """The scene dict: our camera, the environment as an emitter (no other light), the
    containers (world meshes with our cylindrical texture coordinates), the table and the
    liquid as a dielectric of ``optics``' IOR with its medium inside. ``crop``: (x, y,
    width, height) of the image to trace, None: all of it."""
    eye, forward, up = camera.pose[:3, 3], -camera.pose[:3, 2], camera.pose[:3, 1]
    rot = np.array([[math.cos(math.radians(rotation_deg)), -math.sin(math.radians(rotation_deg)), 0.0],
                    [math.sin(math.radians(rotation_deg)), math.cos(math.radians(rotation_deg)), 0.0], [0, 0, 1.0]])
    env_to_world = np.eye(4)
    env_to_world[:3, :3] = rot @ ENV_TO_MITSUBA.T
    scene = {
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": MAX_DEPTH_SCATTERING if optics.scatters else MAX_DEPTH,
                       "rr_depth": MAX_DEPTH_SCATTERING if optics.turbid else RR_DEPTH},
        "sensor": {"type": "perspective", "fov": camera.hfov_deg, "fov_axis": "x",
                   "to_world": mi.ScalarTransform4f().look_at(origin=eye.tolist(), target=(eye + forward).tolist(),
                                                              up=up.tolist()),
                   "film": {"type": "hdrfilm", "width": camera.width, "height": camera.height,
                            "rfilter": {"type": "box"}, "pixel_format": "rgb", **_film_crop(crop)}},
        "environment": {"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(env.radiance)),
                        "to_world": mi.ScalarTransform4f(env_to_world.tolist())},
    }
    for name, (mesh, pose, texture, tiles) in containers.items():
        body, faces, uv = cylindrical_uv(mesh.vertices, mesh.faces)
        world = body @ pose[:3, :3].T + pose[:3, 3]
        scene[name] = {"type": "ply", "filename": _write_ply(tmp / f"{name}.ply", world, faces, uv),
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
                           "bsdf": {"type": "dielectric", "int_ior": float(optics.ior), "ext_ior": 1.0}}
        interior = medium_dict(optics)
        if interior is not None:
            scene["liquid"]["interior"] = interior
    return scene


def _film_crop(crop: tuple | None) -> dict:
    if crop is None:
        return {}
    x, y, width, height = crop
    return {"crop_offset_x": x, "crop_offset_y": y, "crop_width": width, "crop_height": height}


def liquid_crop(mask: np.ndarray, margin_px: int = CROP_MARGIN_PX) -> tuple[int, int, int, int]:
    """(x, y, width, height) of the box around ``mask`` (H, W) bool, ``margin_px`` wider on
    every side within the image."""
    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    x0, y0 = max(int(xs.min()) - margin_px, 0), max(int(ys.min()) - margin_px, 0)
    x1, y1 = min(int(xs.max()) + 1 + margin_px, w), min(int(ys.max()) + 1 + margin_px, h)
    return x0, y0, x1 - x0, y1 - y0


def mae(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    return float(np.abs(a.astype(np.float64) - b.astype(np.float64))[mask].mean())


@dataclass
class Tally:
    """One liquid in one environment: per frame its liquid pixels and the errors of ours,
    the negative and ours outside the liquid against the reference, and the reference's
    noise; the images of the figure's frames."""

    frames: list = field(default_factory=list)  # (frame, liquid px, ours, negative, outside, noise, outside px)
    images: dict = field(default_factory=dict)  # frame -> (ours, reference, negative, mask)

    def weighted(self, column: int) -> float:
        """Column 2-5 of :attr:`frames` weighted by each frame's pixels (outside: column 6)."""
        rows = np.array(self.frames, float)
        weights = rows[:, 6] if column == 4 else rows[:, 1]
        return float((rows[:, column] * weights).sum() / max(weights.sum(), 1.0))


def run_environment(mi, env_name: str, liquids: list[Optics], frames: list[int], spp: int,
                    keep: set[tuple[str, int]]) -> dict[str, Tally]:
    """Every liquid of ``liquids`` on ``frames`` in environment ``env_name``, ours, the
    negative and the reference; the images of (liquid, frame) in ``keep`` are kept."""
    env, rotation_deg = environment(env_name), ENVIRONMENTS[env_name]
    tallies = {optics.name: Tally() for optics in liquids}

    def display(radiance):
        return np.rint(tone_map(radiance, env.exposure) * 255.0).astype(np.uint8)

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
        renderer.set_light(rotation_deg)
        for k in frames:
            poses, liquid = scene.frame_poses(k), scene.liquid(k)
            liquid = touching_walls(liquid, [world_trimesh(scene.containers[n], poses[n]) for n in scene.containers])
            negative = renderer.render(camera, poses, None, liquids[0].shading, backdrop_m)
            containers = {n: (m, np.asarray(poses[n], float), textures[n], TEXTURE_TILES)
                          for n, m in scene.containers.items()}
            for optics in liquids:
                ours = renderer.render(camera, poses, liquid, optics.shading, backdrop_m)
                mask = ours.labels[..., 3] == VISIBLE_LIQUID
                crop = None if (optics.name, env_name) == FIRST or not mask.any() else liquid_crop(mask)
                x, y, w, h = crop or (0, 0, WIDTH, HEIGHT)
                window = (slice(y, y + h), slice(x, x + w))
                started = time.perf_counter()
                mscene = mi.load_dict(mitsuba_scene(mi, tmp, camera, env, rotation_deg, containers, liquid, optics,
                                                    crop))
                halves = [np.asarray(mi.render(mscene, spp=traced_spp(optics, spp) // 2, seed=2 * k + i),
                                     np.float64)[..., :3] for i in range(2)]
                seconds = time.perf_counter() - started
                reference = display((halves[0] + halves[1]) / 2.0)
                ours_rgb, negative_rgb, mask = ours.rgb[window], negative.rgb[window], mask[window]
                outside = ~mask & (ours.labels[window][..., 2] == 0)
                row = (k, int(mask.sum()), mae(ours_rgb, reference, mask), mae(negative_rgb, reference, mask),
                       mae(ours_rgb, reference, outside), mae(display(halves[0]), display(halves[1]), mask) / 2.0,
                       int(outside.sum()))
                tallies[optics.name].frames.append(row)
                print(f"{optics.name} in {env_name}, frame {k}: {row[1]} liquid pixels, MAE ours {row[2]:.1f}, "
                      f"negative {row[3]:.1f}, ours outside the liquid {row[4]:.1f}, the reference's noise about "
                      f"{row[5]:.1f} (0-255); path-traced in {seconds:.0f} s", flush=True)
                if (optics.name, k) in keep:
                    tallies[optics.name].images[k] = (ours_rgb, reference, negative_rgb, mask)
        renderer.release()
    return tallies


def traced_spp(optics: Optics, spp: int) -> int:
    """The reference's samples per pixel for ``optics`` (both halves together)."""
    return max(2, int(spp * TURBID_SPP_SHARE)) if optics.turbid else spp


def figures_of(optics: Optics, env_name: str, tally: Tally, spp: int, version: str, variant: str) -> dict:
    """The results.json figures of one liquid in one environment."""
    ours, negative, outside, noise = (tally.weighted(c) for c in (2, 3, 4, 5))
    per_frame = ", ".join(f"{k} ({n} px) {o:.1f}/{g:.1f}" for k, n, o, g, *_ in tally.frames)
    depth = MAX_DEPTH_SCATTERING if optics.scatters else MAX_DEPTH
    where = (f"{len(tally.frames)} frames of the synthetic pour at {WIDTH}x{HEIGHT}, environment {env_name} turned "
             f"{ENVIRONMENTS[env_name]:g} deg, {optics.name} (IOR {optics.ior}, absorption "
             f"{list(optics.absorption_per_m)} and reduced scattering {list(optics.scattering_per_m)} 1/m), against "
             f"Mitsuba {version} {variant} volumetric path tracing ({traced_spp(optics, spp)} spp in two halves, "
             f"{'the whole image' if (optics.name, env_name) == FIRST else 'the box around the liquid'}, "
             "dielectric liquid with "
             f"its homogeneous medium inside, max depth {depth})")
    names = ("render_vs_pathtraced_liquid_mae", "negative_vs_pathtraced_liquid_mae", None) \
        if (optics.name, env_name) == FIRST else \
        tuple(f"pathtraced_{optics.name}_{env_name}_{kind}_mae" for kind in ("ours", "negative", "noise"))
    figures = {
        names[0]: (ours, "0-255 MAE", f"inside the visible-liquid mask; {where}; the negative scores {negative:.1f}, "
                                      f"the rest of the image {outside:.1f}; the reference's own noise adds about "
                                      f"{noise:.1f}; per frame (liquid pixels) ours/negative: {per_frame}"),
        names[1]: (negative, "0-255 MAE", f"the same frames rendered without liquid, inside the same mask; {where}"),
    }
    if names[2] is not None:
        figures[names[2]] = (noise, "0-255 MAE", "half the error between the reference's two halves, inside the "
                                                 f"same mask: what its own noise adds to the others; {where}")
    return figures


def main() -> None:
    results, _, rest = results_path_from_args()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=256, help="path-traced samples per pixel (two halves)")
    parser.add_argument("--frames", default="8,12,16,20,24,28", help="frames of the 30-frame synthetic pour")
    parser.add_argument("--liquids", default=",".join(LIQUIDS), help="water (clear, IOR 1.33) or names of "
                        "pourgen.liquids")
    parser.add_argument("--environments", default=",".join(DEFAULT_ENVIRONMENTS),
                        help=f"of {', '.join(ENVIRONMENTS)}")
    parser.add_argument("--figure", type=Path, default=FIGURE, help="water's frames in the courtyard")
    parser.add_argument("--liquids-figure", type=Path, default=LIQUIDS_FIGURE,
                        help=f"frame {LIQUIDS_FIGURE_FRAME} of every liquid in every environment")
    args = parser.parse_args(rest)
    frames = [int(k) for k in args.frames.split(",")]
    try:
        liquids = [liquid_optics(name) for name in args.liquids.split(",")]
    except UserError as exc:
        parser.error(str(exc))
    env_names = args.environments.split(",")
    unknown = [name for name in env_names if name not in ENVIRONMENTS]
    if unknown:
        parser.error(f"--environments: {', '.join(unknown)}: not one of {', '.join(ENVIRONMENTS)}")
    mi, variant = import_mitsuba()
    keep = {(FIRST[0], k) for k in frames} | {(o.name, LIQUIDS_FIGURE_FRAME) for o in liquids}
    sheet = []
    for env_name in env_names:  # each environment's figures recorded as soon as they are measured
        tallies = run_environment(mi, env_name, liquids, frames, args.spp, keep)
        figures = {}
        for optics in liquids:
            tally = tallies[optics.name]
            figures.update(figures_of(optics, env_name, tally, args.spp, mi.__version__, variant))
            print(f"{optics.name} in {env_name}, inside the visible liquid over {len(frames)} frames: ours "
                  f"{tally.weighted(2):.1f}, negative {tally.weighted(3):.1f} (ratio "
                  f"{tally.weighted(2) / max(tally.weighted(3), 1e-9):.2f}); outside it ours {tally.weighted(4):.1f}; "
                  f"the reference's own noise about {tally.weighted(5):.1f}", flush=True)
            if (optics.name, env_name) == FIRST:
                write_figure(args.figure, [(f"water, frame {row[0]}", tally.images[row[0]], row)
                                           for row in tally.frames])
            if LIQUIDS_FIGURE_FRAME in tally.images:
                row = next(r for r in tally.frames if r[0] == LIQUIDS_FIGURE_FRAME)
                images = tally.images[LIQUIDS_FIGURE_FRAME]
                if (optics.name, env_name) == FIRST:  # traced whole: the same box as the others
                    x, y, w, h = liquid_crop(images[3])
                    images = tuple(image[y:y + h, x:x + w] for image in images)
                sheet.append((f"{optics.name}, {env_name}", images, row))
        record(results, figures)
        if len(sheet) > 1:
            write_figure(args.liquids_figure, sheet, scale=LIQUIDS_FIGURE_SCALE, row_height_px=LIQUIDS_ROW_PX)


def write_figure(path: Path, rows, scale: float = FIGURE_SCALE, row_height_px: int = HEIGHT) -> None:
    """Per row (a title, its images (ours, reference, negative, mask), its figures): ours,
    the path-traced reference, the negative, each with the liquid's outline, scaled to
    ``row_height_px`` (a crop around the liquid is enlarged, pixels kept square)."""
    import cv2

    from pourgen.records.media import write_png

    def outlined(img, mask):
        edge = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
        out = img.copy()
        out[edge] = (255, 40, 200)
        return cv2.resize(out, None, fx=row_height_px / img.shape[0], fy=row_height_px / img.shape[0],
                          interpolation=cv2.INTER_NEAREST)

    lines = []
    for title, (ours, reference, negative, mask), (_k, _n, ours_mae, neg_mae, *_rest) in rows:
        tiles = []
        for img in (ours, reference, negative):
            tiles += [outlined(img, mask), np.full((row_height_px, 4, 3), 255, np.uint8)]
        line = np.hstack(tiles[:-1])
        cv2.putText(line, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        for i, label in enumerate((f"ours  MAE {ours_mae:.1f}", "path-traced (Mitsuba)",
                                   f"negative  MAE {neg_mae:.1f}")):
            cv2.putText(line, label, (6 + i * (tiles[0].shape[1] + 4), row_height_px - 8), cv2.FONT_HERSHEY_SIMPLEX,
                        0.5, (255, 255, 255), 1, cv2.LINE_AA)
        lines.append(line)
    width = max(line.shape[1] for line in lines)
    padded = []
    for line in lines:
        padded += [np.pad(line, ((0, 0), (0, width - line.shape[1]), (0, 0)), constant_values=255),
                   np.full((4, width, 3), 255, np.uint8)]
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet = np.vstack(padded[:-1])
    write_png(path, cv2.resize(sheet, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))
    print(f"figure: {path}")


if __name__ == "__main__":
    main()
