"""The render passes of one frame: colour with the transparent liquid, labels and depth.

Passes per frame (all at the output resolution, no multisampling so labels stay exact):

1. opaque: containers (textured, lit), table, and the backdrop showing the background-
   video frame (unlit) -> a colour and a distance texture for the liquid pass, and the
   outputs: rgb, labels (visible class in A) and depth in millimetres;
2. the liquid alone -> its nearest back face, the exit normal and distance (the
   thickness pass), and its amodal mask into the labels' B;
3. the nearest liquid surface against the opaque depth buffer -> refracted colour (Snell
   at the front and back surfaces), Fresnel reflection, highlights, written over the
   outputs (the visible class into the labels' A);
4. amodal masks of the containers with the depth test off, each into its own channel.

Negatives skip passes 2 and 3. The projection flips y, so read-back is top row first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pourgen.records import VISIBLE_LIQUID, VISIBLE_NONE, VISIBLE_POURER, VISIBLE_TARGET
from pourgen.render import shaders
from pourgen.render.camera import Camera
from pourgen.render.gl import create_context
from pourgen.render.meshes import MeshData

TABLE_HALF_SIZE_M = 1.5
TABLE_TILE_M = 0.3
AMODAL_MASKS = {VISIBLE_POURER: (True, False, False, False), VISIBLE_TARGET: (False, True, False, False)}
ALL = (True, True, True, True)
# World-space lights: a key light above the front of the table and a weaker fill.
LIGHT_DIRS = (np.array([0.35, -0.45, 1.0]), np.array([-0.7, 0.5, 0.55]))
LIGHT_RGB = (np.array([0.85, 0.83, 0.8]), np.array([0.35, 0.37, 0.4]))
AMBIENT_RGB = np.array([0.32, 0.32, 0.34])


@dataclass(frozen=True)
class LiquidShading:
    """Optics of the liquid: index of refraction, Schlick F0 (0: no reflection at all) and
    whether specular highlights are drawn (a separable additive term)."""

    ior: float
    reflectivity: float
    highlights: bool = True


@dataclass(frozen=True)
class FrameImages:
    """One rendered frame: ``rgb`` (H, W, 3) uint8, ``labels`` (H, W, 4) uint8 in the
    RenderRecord layout, ``depth_mm`` (H, W) uint16 along the camera axis, 0 = no surface."""

    rgb: np.ndarray
    labels: np.ndarray
    depth_mm: np.ndarray


def _mat(m: np.ndarray) -> bytes:
    """A numpy matrix as GL wants it: column-major float32."""
    return np.ascontiguousarray(np.asarray(m, dtype="f4").T).tobytes()


def _set(prog, name: str, value) -> None:
    """Set a uniform if the compiler kept it."""
    member = prog.get(name, None)
    if member is None:
        return
    if isinstance(value, np.ndarray) and value.shape in ((4, 4), (3, 3)):
        member.write(_mat(value))
    elif isinstance(value, np.ndarray):
        member.value = tuple(float(x) for x in value.ravel())
    else:
        member.value = value


def _set_array(prog, name: str, vectors) -> None:
    member = prog.get(name, None)
    if member is not None:
        member.write(np.asarray(vectors, dtype="f4").tobytes())


def _quad(half_x: float, half_y: float) -> MeshData:
    v = np.array([[-half_x, -half_y, 0], [half_x, -half_y, 0], [half_x, half_y, 0], [-half_x, half_y, 0]], "f4")
    n = np.tile(np.array([0, 0, 1], "f4"), (4, 1))
    return MeshData(v, n, np.array([[0, 1, 2], [0, 2, 3]], "u4"))


class _GpuMesh:
    """Vertex and index buffers of one mesh with a vertex array per program (made on first
    use); buffers are reused (and grown when needed) when the mesh changes every frame."""

    def __init__(self, ctx, programs):
        self.ctx, self.programs = ctx, programs
        self.vbo = self.ibo = None
        self.vaos = {}
        self.count = 0

    def upload(self, mesh: MeshData) -> None:
        self.count = 3 * len(mesh.faces)
        if self.count == 0:
            return
        vdata, idata = mesh.interleaved(), mesh.index_bytes()
        if self.vbo is None or self.vbo.size < len(vdata) or self.ibo.size < len(idata):
            self.release()
            self.vbo = self.ctx.buffer(reserve=max(len(vdata), 1024) * 3 // 2)
            self.ibo = self.ctx.buffer(reserve=max(len(idata), 1024) * 3 // 2)
        self.vbo.write(vdata)
        self.ibo.write(idata)

    def draw(self, key: str) -> None:
        """Draw with program ``key`` of the renderer's programs."""
        if not self.count:
            return
        vao = self.vaos.get(key)
        if vao is None:
            prog = self.programs[key]
            attrs = [a for a in ("in_position", "in_normal") if prog.get(a, None) is not None]
            fmt = "3f 3f" if "in_normal" in attrs else "3f 12x"
            vao = self.vaos[key] = self.ctx.vertex_array(prog, [(self.vbo, fmt, *attrs)], self.ibo, 4)
        vao.render(vertices=self.count)

    def release(self) -> None:
        for vao in self.vaos.values():
            vao.release()
        for buf in (self.vbo, self.ibo):
            if buf is not None:
                buf.release()
        self.vaos, self.vbo, self.ibo = {}, None, None


class Renderer:
    """GL resources and passes for frames of ``width`` x ``height`` pixels.

    Set the containers, textures and environment once per sequence, the backdrop image
    once per frame, then call :meth:`render` per frame.
    """

    def __init__(self, width: int, height: int, ctx=None):
        self.ctx = ctx = ctx or create_context()  # first: a one-line error without moderngl or EGL
        import moderngl

        self.mgl = moderngl
        self.width, self.height = int(width), int(height)
        ctx.front_face = "cw"  # the y-flipped projection mirrors the winding
        size = (self.width, self.height)

        def program(fs: str):
            return ctx.program(vertex_shader=shaders.MESH_VS, fragment_shader=fs)

        self.progs = {
            **{kind: program(shaders.opaque_fs(kind)) for kind in shaders.OPAQUE_KINDS},
            "back": program(shaders.LIQUID_BACK_FS),
            "back_closed": program(shaders.LIQUID_BACK_CLOSED_FS),
            "amodal": program(shaders.AMODAL_FS),
        }

        def target(components: int, dtype: str = "f1", linear: bool = False):
            tex = ctx.texture(size, components, dtype=dtype)
            f = moderngl.LINEAR if linear else moderngl.NEAREST
            tex.filter = (f, f)
            tex.repeat_x = tex.repeat_y = False
            return tex

        self.opaque_color = target(4, linear=True)
        self.opaque_distance = target(1, "f4")
        self.back = target(4, "f4")
        self.out_rgb, self.out_labels, self.out_depth = target(4), target(4), target(1, "u2")
        depth = ctx.depth_renderbuffer(size)
        outputs = [self.out_rgb, self.out_labels, self.out_depth]
        self.opaque_fbo = ctx.framebuffer([self.opaque_color, self.opaque_distance, *outputs], depth)
        self.front_fbo = ctx.framebuffer(outputs, depth)  # shares the opaque depth buffer
        self.front_fbo.color_mask = (ALL, (False, False, False, True), ALL)  # labels: the class only
        self.back_fbo = ctx.framebuffer([self.back, self.out_labels], ctx.depth_renderbuffer(size))
        self.back_fbo.color_mask = (ALL, (False, False, True, False))  # labels: the liquid mask only
        self.amodal_fbo = ctx.framebuffer([self.out_labels])
        self.plain_fbo = ctx.framebuffer([target(4)], ctx.depth_renderbuffer(size))

        self.containers: dict[str, tuple[_GpuMesh, int, tuple[float, float]]] = {}
        self.liquid = _GpuMesh(ctx, self.progs)
        self.table = _GpuMesh(ctx, self.progs)
        self.table.upload(_quad(TABLE_HALF_SIZE_M, TABLE_HALF_SIZE_M))
        self.backdrop = _GpuMesh(ctx, self.progs)
        self.backdrop.upload(_quad(1.0, 1.0))
        self.textures: dict[str, object] = {}
        self._mipmapped: dict[str, np.ndarray] = {}
        self.set_texture("table", np.full((2, 2, 3), 160, np.uint8))
        self.set_texture("environment", np.full((2, 4, 3), 128, np.uint8))
        self.set_texture("backdrop", np.zeros((2, 2, 3), np.uint8))
        self.set_texture("plain_liquid", np.full((2, 2, 3), 200, np.uint8))

    # ---- sequence set-up -------------------------------------------------------------
    def set_texture(self, key: str, image: np.ndarray) -> None:
        """Upload an (H, W, 3) uint8 image (top row first) as texture ``key``: "table",
        "environment" (equirectangular, zenith row first), "backdrop", or a container's.
        The table's texture is mip-mapped (it recedes to the horizon); container textures
        are small enough for their size on screen (see ``assets``), which keeps llvmpipe fast."""
        image = np.ascontiguousarray(np.asarray(image)[..., :3], dtype=np.uint8)
        h, w = image.shape[:2]
        if key == "table" and key in self._mipmapped and np.array_equal(self._mipmapped[key], image):
            return  # mip-map generation is slow on llvmpipe: keep the one already built
        tex = self.textures.get(key)
        if tex is None or tex.size != (w, h):
            if tex is not None:
                tex.release()
            tex = self.ctx.texture((w, h), 3, alignment=1)
            tex.repeat_x = tex.repeat_y = key != "backdrop"
            self.textures[key] = tex
        tex.write(image.tobytes())
        if key == "table":
            self._mipmapped[key] = image.copy()
            tex.build_mipmaps()
            tex.filter = (self.mgl.LINEAR_MIPMAP_NEAREST, self.mgl.LINEAR)
        else:
            tex.filter = (self.mgl.LINEAR, self.mgl.LINEAR)

    def set_container(self, name: str, mesh: MeshData, texture: np.ndarray, visible_class: int,
                      tiles: tuple[float, float] = (2.0, 8.0)) -> None:
        """Container ``name`` (body-frame mesh, z its axis) with its texture wrapped
        ``tiles[0]`` times around the axis and ``tiles[1]`` times per metre of height."""
        if name in self.containers:
            self.containers[name][0].release()
        gpu = _GpuMesh(self.ctx, self.progs)
        gpu.upload(mesh)
        self.set_texture(f"container:{name}", texture)
        self.containers[name] = (gpu, int(visible_class), tiles)

    def clear_containers(self) -> None:
        """Forget every container (a new scene)."""
        for gpu, _cls, _tiles in self.containers.values():
            gpu.release()
        self.containers = {}

    def set_backdrop_image(self, image: np.ndarray) -> None:
        """The current background-video frame, (H, W, 3) uint8."""
        self.set_texture("backdrop", image)

    # ---- per-frame passes ------------------------------------------------------------
    @staticmethod
    def projection(camera: Camera) -> np.ndarray:
        """The camera's projection with y flipped (targets stored top row first)."""
        return np.diag([1.0, -1.0, 1.0, 1.0]) @ camera.projection()

    def _backdrop_model(self, camera: Camera, distance_m: float) -> tuple[np.ndarray, tuple, tuple]:
        """Model matrix (the unit quad scaled) and texture mapping of a quad filling the
        frustum at ``distance_m`` in front of the camera."""
        half_h = 1.01 * distance_m * math.tan(camera.vfov_rad / 2.0)
        half_w = half_h * camera.width / camera.height
        model = camera.pose @ np.diag([half_w, half_h, 1.0, 1.0])
        model[:3, 3] = camera.pose[:3, 3] - distance_m * camera.pose[:3, 2]
        tw, th = self.textures["backdrop"].size
        # Cover the image with the video frame, cropping its longer side; rows top-down.
        aspect, video_aspect = camera.width / camera.height, tw / th
        crop_u, crop_v = min(1.0, aspect / video_aspect), min(1.0, video_aspect / aspect)
        return model, (crop_u / 2.0, -crop_v / 2.0), (0.5, 0.5)

    def _opaque_pass(self, fbo, camera: Camera, view: np.ndarray, proj: np.ndarray,
                     poses: dict[str, np.ndarray], backdrop_distance_m: float,
                     plain_liquid: bool = False) -> None:
        ctx = self.ctx
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(self.mgl.DEPTH_TEST)
        ctx.disable(self.mgl.BLEND | self.mgl.CULL_FACE)
        for kind in shaders.OPAQUE_KINDS:
            prog = self.progs[kind]
            _set(prog, "u_view", view)
            _set(prog, "u_proj", proj)
            _set(prog, "u_eye_world", camera.pose[:3, 3])
            _set_array(prog, "u_light_dir", [d / np.linalg.norm(d) for d in LIGHT_DIRS])
            _set_array(prog, "u_light_rgb", LIGHT_RGB)
            _set(prog, "u_ambient_rgb", AMBIENT_RGB)
            _set(prog, "u_texture", 0)
        # Front to back, so the depth test rejects hidden table and backdrop fragments early.
        if plain_liquid:
            self._draw_opaque("table", self.liquid, "plain_liquid", np.eye(4), (1.0, 1.0), float(VISIBLE_LIQUID))
        for name, (gpu, cls, tiles) in self.containers.items():
            self._draw_opaque("container", gpu, f"container:{name}", poses[name], (tiles[0], -tiles[1]), float(cls))
        tile = 1.0 / TABLE_TILE_M
        self._draw_opaque("table", self.table, "table", np.eye(4), (tile, tile), float(VISIBLE_NONE))
        model, scale, offset = self._backdrop_model(camera, backdrop_distance_m)
        self._draw_opaque("backdrop", self.backdrop, "backdrop", model, scale, float(VISIBLE_NONE), offset)

    def _draw_opaque(self, kind: str, gpu: _GpuMesh, texture: str, model, scale, cls: float,
                     offset=(0.0, 0.0)) -> None:
        prog = self.progs[kind]
        self.textures[texture].use(location=0)
        _set(prog, "u_model", np.asarray(model, float))
        _set(prog, "u_tex_scale", np.asarray(scale, float))
        _set(prog, "u_tex_offset", np.asarray(offset, float))
        _set(prog, "u_class", cls)
        _set(prog, "u_shininess", 40.0)
        _set(prog, "u_specular", 0.25)
        gpu.draw(kind)

    def _liquid_passes(self, camera: Camera, view: np.ndarray, proj: np.ndarray, shading: LiquidShading,
                       closed: bool) -> None:
        ctx = self.ctx
        ctx.enable(self.mgl.DEPTH_TEST)
        ctx.disable(self.mgl.BLEND | self.mgl.CULL_FACE)

        back = "back_closed" if closed else "back"
        prog = self.progs[back]
        _set(prog, "u_view", view)
        _set(prog, "u_proj", proj)
        _set(prog, "u_model", np.eye(4))
        self.back_fbo.use()
        self.back_fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        if closed:  # its back faces alone cover its silhouette
            ctx.enable(self.mgl.CULL_FACE)
            ctx.cull_face = "front"
        self.liquid.draw(back)

        key = self._front_program(shading)
        prog = self.progs[key]
        _set(prog, "u_view", view)
        _set(prog, "u_proj", proj)
        _set(prog, "u_model", np.eye(4))
        _set(prog, "u_view_to_world", camera.pose[:3, :3])
        _set(prog, "u_size", np.array([self.width, self.height], float))
        _set(prog, "u_ior", float(shading.ior))
        _set(prog, "u_reflectivity", float(shading.reflectivity))
        _set_array(prog, "u_light_dir_view", [view[:3, :3] @ (d / np.linalg.norm(d)) for d in LIGHT_DIRS])
        _set_array(prog, "u_light_rgb", LIGHT_RGB)
        _set(prog, "u_liquid_shininess", 180.0)
        _set(prog, "u_liquid_specular", 0.9)
        _set(prog, "u_liquid_class", float(VISIBLE_LIQUID))
        for i, (name, tex) in enumerate([("u_opaque_color", self.opaque_color),
                                         ("u_opaque_distance", self.opaque_distance),
                                         ("u_back", self.back), ("u_env", self.textures["environment"])]):
            tex.use(location=i)
            _set(prog, name, i)
        # The nearest surface of a closed mesh faces the camera; an open sheet (a clipped
        # surface) is drawn on both sides, whichever way it winds.
        self.front_fbo.use()
        ctx.cull_face = "back"
        self.liquid.draw(key)

    def _front_program(self, shading: LiquidShading) -> str:
        """The key of the liquid program for ``shading`` (compiled on first use)."""
        flags = (shading.ior != 1.0, shading.reflectivity > 0.0, bool(shading.highlights))
        key = "front:" + "".join("1" if f else "0" for f in flags)
        if key not in self.progs:
            self.progs[key] = self.ctx.program(vertex_shader=shaders.MESH_VS,
                                               fragment_shader=shaders.liquid_front_fs(*flags))
        return key

    def _amodal_pass(self, view: np.ndarray, proj: np.ndarray, poses: dict[str, np.ndarray]) -> None:
        ctx, prog = self.ctx, self.progs["amodal"]
        ctx.disable(self.mgl.DEPTH_TEST | self.mgl.CULL_FACE | self.mgl.BLEND)
        _set(prog, "u_view", view)
        _set(prog, "u_proj", proj)
        for name, (gpu, cls, _tiles) in self.containers.items():
            self.amodal_fbo.color_mask = AMODAL_MASKS[cls]
            self.amodal_fbo.use()  # moderngl applies a framebuffer's colour mask on use()
            _set(prog, "u_model", np.asarray(poses[name], float))
            gpu.draw("amodal")

    def render(self, camera: Camera, poses: dict[str, np.ndarray], liquid: MeshData | None,
               shading: LiquidShading, backdrop_distance_m: float) -> FrameImages:
        """Render one frame. ``poses`` maps each container to its (4, 4) body -> world pose;
        ``liquid`` is the world-frame liquid surface (None or empty: no liquid, a negative);
        the backdrop stands ``backdrop_distance_m`` in front of the camera."""
        self._check_camera(camera)
        self._check_poses(poses)
        view, proj = camera.view(), self.projection(camera)
        has_liquid = liquid is not None and not liquid.empty
        if has_liquid:
            self.liquid.upload(liquid)
        self._opaque_pass(self.opaque_fbo, camera, view, proj, poses, backdrop_distance_m)
        if has_liquid:
            self._liquid_passes(camera, view, proj, shading, liquid.closed)
        self._amodal_pass(view, proj, poses)

        h, w, fbo = self.height, self.width, self.opaque_fbo
        rgb = np.frombuffer(fbo.read(components=3, attachment=2, alignment=1), np.uint8)
        labels = np.frombuffer(fbo.read(components=4, attachment=3, alignment=1), np.uint8)
        depth = np.frombuffer(fbo.read(components=1, attachment=4, alignment=1, dtype="u2"), np.uint16)
        return FrameImages(rgb.reshape(h, w, 3), labels.reshape(h, w, 4), depth.reshape(h, w))

    def render_plain(self, camera: Camera, poses: dict[str, np.ndarray], liquid: MeshData | None,
                     backdrop_distance_m: float) -> np.ndarray:
        """A plain one-pass colour render of the same scene (the liquid drawn as an opaque
        lit surface), read back as (H, W, 3) uint8: the baseline of ``bench/bench_render.py``."""
        self._check_camera(camera)
        self._check_poses(poses)
        has_liquid = liquid is not None and not liquid.empty
        if has_liquid:
            self.liquid.upload(liquid)
        self._opaque_pass(self.plain_fbo, camera, camera.view(), self.projection(camera), poses,
                          backdrop_distance_m, plain_liquid=has_liquid)
        rgb = np.frombuffer(self.plain_fbo.read(components=3, alignment=1), np.uint8)
        return rgb.reshape(self.height, self.width, 3)

    def _check_poses(self, poses: dict[str, np.ndarray]) -> None:
        missing = sorted(set(self.containers) - set(poses))
        if missing:
            raise ValueError(f"no pose for container(s) {missing}")

    def _check_camera(self, camera: Camera) -> None:
        if (camera.width, camera.height) != (self.width, self.height):
            raise ValueError(f"camera is {camera.width}x{camera.height}, renderer {self.width}x{self.height}")

    def release(self) -> None:
        """Free the GL context and everything in it."""
        self.ctx.release()
