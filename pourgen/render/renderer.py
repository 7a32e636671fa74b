"""The render passes of one frame: colour with the transparent liquid, labels and depth.

Passes per frame (all at the output resolution, no multisampling so labels stay exact):

0. shadow map: containers and liquid seen from the environment's main (key) light;
1. opaque: containers (textured, glazed), table, and the backdrop (the environment in the
   camera's direction with moving objects, or a video frame), lit by the environment
   and the shadowed key light -> a colour and a distance texture for the liquid pass,
   and the outputs: rgb, labels (visible class in A) and depth in millimetres;
2. the liquid alone -> its nearest back face, the exit normal and distance (the
   thickness pass), and its amodal mask into the labels' B;
3. the nearest liquid surface against the opaque depth buffer -> refracted colour (Snell
   at the front and back surfaces), Fresnel reflection, highlights, written over the
   outputs (the visible class into the labels' A);
4. amodal masks of the containers with the depth test off, each into its own channel.

Negatives skip passes 2 and 3. Shading never touches the label and depth outputs, which
come from the same rasterised geometry whatever the light. The projection flips y, so
read-back is top row first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pourgen.records import VISIBLE_LIQUID, VISIBLE_NONE, VISIBLE_POURER, VISIBLE_TARGET
from pourgen.render import lighting, medium, occlusion, shaders, shadows
from pourgen.render.assets import srgb_to_linear
from pourgen.render.camera import FAR_M, Camera
from pourgen.render.environments import Environment, environment_from_radiance
from pourgen.render.gl import create_context
from pourgen.render.gpu import GpuMesh, Texture, Textures
from pourgen.render.lighting import rotation_z, tone_map
from pourgen.render.meshes import MeshData, is_closed, signed_volume_m3
from pourgen.render.shaders import Surface
from pourgen.render.textures import Material

TABLE_HALF_SIZE_M = 1.5
TABLE_TILE_M = 0.3
AMODAL_MASKS = {VISIBLE_POURER: (True, False, False, False), VISIBLE_TARGET: (False, True, False, False)}
ALL = (True, True, True, True)
FAR_DISTANCE_M = 1.0e6  # the shadow map's "nothing here"
ENV_BACKDROP_DISTANCE_M = 0.8 * FAR_M
_BENEATH = "beneath"  # the programs' key of the surfaces under the liquid (with the surface kind)
BENEATH_MARGIN_PX = 8  # the surfaces under the liquid are drawn this far around its projection
REFLECTION_STEP_M = 0.015  # 16 steps: what a reflection meets within 24 cm is found on screen
MATT, SATIN = Material(0.0, 1.0), Material(0.04, 0.25)
# The texture each backdrop surface shows: a video frame, or what passes over the environment.
BACKDROP_TEXTURES = {Surface.BACKDROP: Texture.BACKDROP, Surface.BACKDROP_ENV: Texture.OVERLAY}


@dataclass(frozen=True)
class LiquidShading:
    """Optics of the liquid: index of refraction, Schlick F0 (0: no reflection at all),
    whether specular highlights are drawn (a separable additive term), and its optical
    absorption and reduced scattering coefficients per RGB channel in 1/m (zero: a clear
    liquid; see :mod:`pourgen.render.medium`)."""

    ior: float
    reflectivity: float
    highlights: bool = True
    absorption_per_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scattering_per_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def has_medium(self) -> bool:
        return medium.has_medium(self.absorption_per_m, self.scattering_per_m)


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


@dataclass
class _Container:
    """A container on the GPU: its mesh, visible class, texture tiling and coat; the
    corners of its body-frame bounding box (8, 4) and its radius about the body z axis in
    metres; its baked visibility and the mean (linear) albedo of its texture; ``closed``:
    watertight and wound outwards (its faces away from a light may be culled)."""

    gpu: GpuMesh
    visible_class: int
    tiles: tuple[float, float]
    material: Material
    corners: np.ndarray
    radius_m: float
    occlusion: occlusion.Occlusion
    albedo: np.ndarray  # (3,) mean linear albedo of its texture per channel
    closed: bool
    wet: tuple | None = None  # (pose and IOR, occlusion.submerged_weights of them)


class Renderer:
    """GL resources and passes for frames of ``width`` x ``height`` pixels.

    Set the containers, table and environment once per sequence, the light and backdrop
    (overlay or image) once per frame, then call :meth:`render` per frame.
    """

    def __init__(self, width: int, height: int, ctx=None):
        self.ctx = ctx = ctx or create_context()  # first: a one-line error without moderngl or EGL
        import moderngl

        self.mgl = moderngl
        self.width, self.height = int(width), int(height)
        ctx.front_face = "cw"  # the y-flipped projection mirrors the winding
        size = (self.width, self.height)

        def program(fs: str, vs: str = shaders.MESH_VS):
            return ctx.program(vertex_shader=vs, fragment_shader=fs)

        self.progs = {
            **{surface: program(shaders.opaque_fs(surface), shaders.opaque_vs(surface)) for surface in Surface},
            "back": program(shaders.LIQUID_BACK_FS),
            "back_closed": program(shaders.LIQUID_BACK_CLOSED_FS),
            "amodal": program(shaders.AMODAL_FS),
            "shadow": program(shaders.SHADOW_FS),
        }
        # the opaque surfaces again, those nearer than the liquid's back surface peeled
        # away: what the liquid's refraction sees (the floor of a pool behind the rim)
        for surface in Surface:
            self.progs[_BENEATH, surface] = program(shaders.opaque_fs(surface, beneath=True),
                                                    shaders.opaque_vs(surface))

        def target(components: int, dtype: str = "f1", linear: bool = False):
            tex = ctx.texture(size, components, dtype=dtype)
            f = moderngl.LINEAR if linear else moderngl.NEAREST
            tex.filter = (f, f)
            tex.repeat_x = tex.repeat_y = False
            return tex

        self.opaque_color = target(4, linear=True)
        self.opaque_distance = target(1, "f4")
        self.opaque_irradiance = target(4, "f2")
        self.back = target(4, "f4")
        self.beneath_color = target(4, linear=True)
        self.beneath_distance = target(1, "f4")
        self.out_rgb, self.out_labels, self.out_depth = target(4), target(4), target(1, "u2")
        depth = ctx.depth_renderbuffer(size)
        outputs = [self.out_rgb, self.out_labels, self.out_depth]
        self.opaque_fbo = ctx.framebuffer([self.opaque_color, self.opaque_distance, *outputs, self.opaque_irradiance],
                                          depth)
        self.front_fbo = ctx.framebuffer(outputs, depth)  # shares the opaque depth buffer
        self.front_fbo.color_mask = (ALL, (False, False, False, True), ALL)  # labels: the class only
        self.back_fbo = ctx.framebuffer([self.back, self.out_labels], ctx.depth_renderbuffer(size))
        self.back_fbo.color_mask = (ALL, (False, False, True, False))  # labels: the liquid mask only
        self.beneath_fbo = ctx.framebuffer([self.beneath_color, self.beneath_distance], ctx.depth_renderbuffer(size))
        self.amodal_fbo = ctx.framebuffer([self.out_labels])
        self.plain_fbo = ctx.framebuffer([target(4)], ctx.depth_renderbuffer(size))
        self.shadow_map = ctx.texture((shadows.SHADOW_MAP_PX, shadows.SHADOW_MAP_PX), 2, dtype="f4")
        self.shadow_map.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.shadow_map.repeat_x = self.shadow_map.repeat_y = False
        self.shadow_fbo = ctx.framebuffer([self.shadow_map])

        self.containers: dict[str, _Container] = {}
        self._baked: dict[bytes, occlusion.Occlusion] = {}  # by mesh bytes: a sequence's containers recur
        self.sky_directions = occlusion.sphere_directions()
        self.liquid = GpuMesh(ctx, self.progs)
        self.table = GpuMesh(ctx, self.progs)
        self.table.upload(_quad(TABLE_HALF_SIZE_M, TABLE_HALF_SIZE_M))
        self.table_material = Material(0.04, 0.35)
        self.table_albedo = np.full(3, 0.4)
        self.backdrop = GpuMesh(ctx, self.progs)
        self.backdrop.upload(_quad(1.0, 1.0))
        self.textures = Textures(ctx)
        self.set_texture(Texture.TABLE, np.full((2, 2, 3), 160, np.uint8))
        self.set_texture(Texture.BACKDROP, np.zeros((2, 2, 3), np.uint8))
        self.set_texture(Texture.PLAIN_LIQUID, np.full((2, 2, 3), 200, np.uint8))
        self.env: Environment | None = None
        self.env_texture = None
        self._submerged = None  # (environment, IOR, lighting.submerged_share of them)
        self.beneath_box = (0, 0, 0, 0)  # where the surfaces under the liquid were last drawn
        self.backdrop_surface = Surface.BACKDROP
        self.liquid_transmittance = 1.0
        self.set_environment_radiance("uniform", np.full((8, 16, 3), 0.5, np.float32))
        self.set_light()

    # ---- sequence set-up -------------------------------------------------------------
    def set_texture(self, kind: Texture, image: np.ndarray, name: str = "") -> None:
        """Upload an (H, W, 3) uint8 image (top row first; the overlay's (H, W, 4) RGBA) as
        the texture of ``kind`` (a container's: of container ``name``), stored and sampled
        as :data:`pourgen.render.gpu.TEXTURE_POLICY` says for its kind."""
        self.textures.upload(kind, image, name)

    def set_container(self, name: str, mesh: MeshData, texture: np.ndarray, visible_class: int,
                      tiles: tuple[float, float] = (2.0, 8.0), material: Material = SATIN) -> None:
        """Container ``name`` (body-frame mesh, z its axis, its opening up) with its texture
        wrapped ``tiles[0]`` times around the axis and ``tiles[1]`` times per metre of height."""
        if name in self.containers:
            self.containers[name].gpu.release()
        gpu = GpuMesh(self.ctx, self.progs)
        gpu.upload(mesh)
        self.set_texture(Texture.CONTAINER, texture, name)
        if mesh.empty:
            lo = hi = np.zeros(3)
        else:
            lo, hi = mesh.vertices.min(axis=0).astype(float), mesh.vertices.max(axis=0).astype(float)
        radius = float(np.linalg.norm(mesh.vertices[:, :2], axis=1).max()) if not mesh.empty else 0.0
        corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        key = mesh.interleaved() + mesh.index_bytes()
        if key not in self._baked:
            baked = occlusion.bake(self.ctx, self.progs["shadow"], mesh)
            self._baked = {**dict(list(self._baked.items())[-7:]), key: baked}
        albedo = srgb_to_linear(texture).reshape(-1, 3).mean(axis=0) if np.asarray(texture).size else np.zeros(3)
        closed = not mesh.empty and is_closed(mesh.faces, len(mesh.vertices)) and \
            signed_volume_m3(mesh.vertices, mesh.faces) > 0.0
        self.containers[name] = _Container(gpu, int(visible_class), tiles, material, corners, radius,
                                           self._baked[key], albedo, closed)

    def clear_containers(self) -> None:
        """Forget every container (a new scene)."""
        for container in self.containers.values():
            container.gpu.release()
        self.containers = {}

    def set_table(self, texture: np.ndarray, material: Material) -> None:
        """The table top's texture (tiled every TABLE_TILE_M) and coat."""
        self.set_texture(Texture.TABLE, texture)
        self.table_material = material
        self.table_albedo = srgb_to_linear(texture).reshape(-1, 3).mean(axis=0)

    def set_environment(self, env: Environment) -> None:
        """The environment that lights the scene and is reflected, refracted and (with
        :meth:`set_backdrop_overlay`) seen behind it; uploaded as a mip-mapped float16 texture."""
        if env is self.env:
            return
        # RGBA: four half floats per texel (8 bytes) sample faster in llvmpipe than three.
        radiance = np.ascontiguousarray(np.concatenate([env.radiance, np.ones_like(env.radiance[..., :1])], axis=-1),
                                        dtype="f2")
        h, w = radiance.shape[:2]
        if self.env_texture is not None:
            self.env_texture.release()
        tex = self.ctx.texture((w, h), 4, radiance.tobytes(), dtype="f2")
        tex.repeat_x, tex.repeat_y = True, False
        tex.build_mipmaps()
        # Each lookup names its level (a coat's blur is one level for the whole surface):
        # the nearest level, bilinear, reads half the texels of blending two.
        tex.filter = (self.mgl.LINEAR_MIPMAP_NEAREST, self.mgl.LINEAR)
        self.env, self.env_texture = env, tex

    def set_environment_radiance(self, name: str, radiance: np.ndarray) -> None:
        """:meth:`set_environment` from an equirectangular linear radiance map (H, W, 3)."""
        self.set_environment(environment_from_radiance(name, radiance))

    def set_light(self, rotation_deg: float = 0.0, exposure_gain: float = 1.0) -> None:
        """This frame's environment rotation about world z and a factor on the
        environment's auto exposure (the exposure variable, light changes)."""
        self.env_rotation = rotation_z(rotation_deg)
        self.exposure_gain = float(exposure_gain)

    def set_backdrop_image(self, image: np.ndarray) -> None:
        """Show a picture behind the scene: the current background-video frame, (H, W, 3) uint8."""
        self.set_texture(Texture.BACKDROP, image)
        self.backdrop_surface = Surface.BACKDROP

    def set_backdrop_overlay(self, overlay: np.ndarray) -> None:
        """Show the environment behind the scene, with the moving objects of ``overlay``
        (H, W, 4) uint8 RGBA (colour as albedo, alpha as coverage) in front of it."""
        self.set_texture(Texture.OVERLAY, overlay)
        self.backdrop_surface = Surface.BACKDROP_ENV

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
        tw, th = self.textures.get(BACKDROP_TEXTURES[self.backdrop_surface]).size
        # Cover the image with the video frame, cropping its longer side; rows top-down.
        aspect, video_aspect = camera.width / camera.height, tw / th
        crop_u, crop_v = min(1.0, aspect / video_aspect), min(1.0, video_aspect / aspect)
        return model, (crop_u / 2.0, -crop_v / 2.0), (0.5, 0.5)

    def _upload_sky(self, poses: dict[str, np.ndarray], wet_ior: float | None) -> None:
        """Each container's per-vertex sky light for this frame's pose and environment, in
        air and (``wet_ior``: a refracting liquid in the frame) under a level surface of
        that liquid (:func:`occlusion.submerged_weights`, kept while the pose stands)."""
        below = lighting.table_radiance(self.env, self.table_albedo)
        for name, c in self.containers.items():
            if c.gpu.count == 0:
                continue
            rotation = np.asarray(poses[name], float)[:3, :3]
            args = (self.sky_directions, rotation, self.env, self.env_rotation.T, below, c.albedo)
            irradiance = occlusion.sky_irradiance(c.occlusion, *args)
            wet = irradiance
            if wet_ior is not None:
                key = (rotation.tobytes(), wet_ior)
                if c.wet is None or c.wet[0] != key:
                    c.wet = (key, occlusion.submerged_weights(c.occlusion, self.sky_directions, rotation, wet_ior))
                wet = occlusion.submerged_irradiance(c.occlusion, c.wet[1], irradiance, *args)
            c.gpu.upload_sky(np.hstack([irradiance, c.occlusion.open[:, None], wet]))

    def _lighting_uniforms(self, prog) -> None:
        env = self.env
        _set(prog, "u_world_to_env", self.env_rotation.T)
        _set_array(prog, "u_sh", lighting.objects_sh(env, self.table_albedo))
        _set(prog, "u_exposure", float(env.exposure * self.exposure_gain))
        _set(prog, "u_key_dir", lighting.key_dir_world(env, self.env_rotation))
        _set(prog, "u_key_rgb", env.key_rgb.astype(float))

    def _shadow_pass(self, poses: dict[str, np.ndarray], liquid: MeshData | None, casters) -> shadows.ShadowFrame:
        """Render the shadow map of the key light for ``casters`` (container names) and
        ``liquid`` (None: no liquid shadow); returns where the map looks from."""
        has_liquid = liquid is not None and not liquid.empty
        bounds = np.array([liquid.vertices.min(axis=0), liquid.vertices.max(axis=0)], float) if has_liquid else None
        points = shadows.caster_points([(poses[n], c.corners) for n, c in self.containers.items()], bounds)
        frame = shadows.fit(points, lighting.key_dir_world(self.env, self.env_rotation))
        self.shadow_fbo.use()
        self.shadow_fbo.clear(FAR_DISTANCE_M, FAR_DISTANCE_M, 0.0, 0.0)
        if frame is shadows.EMPTY:
            return frame
        ctx, prog, px = self.ctx, self.progs["shadow"], frame.map_px
        # Nothing is drawn into the border texels, which lookups outside the map clamp to.
        self.shadow_fbo.scissor = (1, 1, px - 2, px - 2)
        ctx.disable(self.mgl.DEPTH_TEST | self.mgl.CULL_FACE)
        ctx.enable(self.mgl.BLEND)
        ctx.blend_equation = self.mgl.MIN
        _set(prog, "u_view", frame.view)
        _set(prog, "u_proj", frame.proj)
        # Of a closed mesh the nearest surface towards the light faces it: the faces turned
        # away change no minimum and are culled. This projection keeps y, so light-facing
        # faces wind counter-clockwise, which the context (clockwise fronts, for the
        # camera's flipped y) calls back faces.
        ctx.cull_face = "front"
        for name in casters:
            _set(prog, "u_model", np.asarray(poses[name], float))
            _set(prog, "u_caster", np.array([1.0, 0.0]))
            self._cull_if(self.containers[name].closed)
            self.containers[name].gpu.draw("shadow")
        if has_liquid:
            _set(prog, "u_model", np.eye(4))
            _set(prog, "u_caster", np.array([0.0, 1.0]))
            self._cull_if(liquid.closed)
            self.liquid.draw("shadow")
        ctx.disable(self.mgl.CULL_FACE)
        ctx.blend_equation = self.mgl.FUNC_ADD
        ctx.disable(self.mgl.BLEND)
        self.shadow_fbo.scissor = None
        return frame

    def _cull_if(self, closed: bool) -> None:
        if closed:
            self.ctx.enable(self.mgl.CULL_FACE)
        else:
            self.ctx.disable(self.mgl.CULL_FACE)

    def _opaque_pass(self, fbo, camera: Camera, view: np.ndarray, proj: np.ndarray,
                     poses: dict[str, np.ndarray], backdrop_distance_m: float, shadow: shadows.ShadowFrame,
                     plain_liquid: bool = False, beneath: bool = False, wet_ior: float | None = None) -> None:
        """The opaque surfaces into ``fbo``; with ``beneath``, only those not nearer than
        the liquid's back surface (its back pass drawn first) and within
        :attr:`beneath_box`, which its refraction reads, those the liquid lies on lit as
        under a level surface of it. ``wet_ior``: the liquid's IOR when it refracts (the
        containers' light under it is made ready in the first pass)."""
        ctx = self.ctx
        if not beneath:
            self._upload_sky(poses, wet_ior)
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(self.mgl.DEPTH_TEST)
        ctx.disable(self.mgl.BLEND | self.mgl.CULL_FACE)
        self.env_texture.use(location=1)
        self.shadow_map.use(location=2)
        if beneath:
            self.back.use(location=3)
        contacts = lighting.contacts([(poses[n], c.corners, c.radius_m) for n, c in self.containers.items()])
        for surface in Surface:
            prog = self.progs[(_BENEATH, surface) if beneath else surface]
            if beneath:
                _set(prog, "u_liquid_back", 3)
                _set(prog, "u_box", np.array(self.beneath_box, float))
                _set(prog, "u_ior", float(wet_ior))
                _set(prog, "u_table_submerged", self._submerged_share(float(wet_ior)))
            _set(prog, "u_view", view)
            _set(prog, "u_proj", proj)
            _set(prog, "u_eye_world", camera.pose[:3, 3])
            _set(prog, "u_texture", 0)
            _set(prog, "u_env", 1)
            _set(prog, "u_shadow", 2)
            self._lighting_uniforms(prog)
            self._shadow_uniforms(prog, shadow)
            _set(prog, "u_table_irradiance", lighting.table_irradiance(self.env, self.env_rotation))
            _set_array(prog, "u_contact", contacts)
        # Front to back, so the depth test rejects hidden table and backdrop fragments early.
        if plain_liquid:
            self._draw_opaque(Surface.TABLE, self.liquid, self.textures.get(Texture.PLAIN_LIQUID), np.eye(4),
                              (1.0, 1.0), float(VISIBLE_LIQUID), material=MATT)
        for name, c in self.containers.items():
            self._draw_opaque(Surface.CONTAINER, c.gpu, self.textures.get(Texture.CONTAINER, name), poses[name],
                              (c.tiles[0], -c.tiles[1]), float(c.visible_class), material=c.material, beneath=beneath)
        tile = 1.0 / TABLE_TILE_M
        self._draw_opaque(Surface.TABLE, self.table, self.textures.get(Texture.TABLE), np.eye(4), (tile, tile),
                          float(VISIBLE_NONE), material=self.table_material, beneath=beneath)
        # A video frame is a picture behind the scene; the environment is at infinity, so
        # its backdrop stands behind the whole table (near the far plane).
        surface = self.backdrop_surface
        distance = ENV_BACKDROP_DISTANCE_M if surface is Surface.BACKDROP_ENV else backdrop_distance_m
        model, scale, offset = self._backdrop_model(camera, distance)
        texture = self.textures.get(BACKDROP_TEXTURES[surface])
        self._draw_opaque(surface, self.backdrop, texture, model, scale, float(VISIBLE_NONE), offset, beneath=beneath)

    def _shadow_uniforms(self, prog, shadow: shadows.ShadowFrame) -> None:
        _set(prog, "u_light_matrix", shadow.to_map)
        _set(prog, "u_shadow_offset_m", 1.5 * shadow.texel_m)
        _set(prog, "u_shadow_texel", np.array(shadow.texel, float))
        _set(prog, "u_shadow_radius", shadows.penumbra_px(self.env.key_spread_rad, shadow.texel_m))
        _set(prog, "u_liquid_transmittance", self.liquid_transmittance)

    def _draw_opaque(self, surface: Surface, gpu: GpuMesh, texture, model, scale, cls: float,
                     offset=(0.0, 0.0), material: Material = MATT, beneath: bool = False) -> None:
        key = (_BENEATH, surface) if beneath else surface
        prog = self.progs[key]
        texture.use(location=0)
        _set(prog, "u_model", np.asarray(model, float))
        _set(prog, "u_tex_scale", np.asarray(scale, float))
        _set(prog, "u_tex_offset", np.asarray(offset, float))
        _set(prog, "u_class", cls)
        _set(prog, "u_f0", float(material.f0))
        _set(prog, "u_roughness", float(material.roughness))
        _set(prog, "u_env_lod", lighting.env_lod(material.roughness, self.env.radiance.shape[1]))
        gpu.draw(key)

    def _liquid_passes(self, camera: Camera, view: np.ndarray, proj: np.ndarray, shading: LiquidShading,
                       closed: bool, beneath=None) -> None:
        """The liquid's back surface, then (``beneath``: a callable drawing the opaque
        surfaces under it, :meth:`_opaque_pass` with ``beneath``) what its refraction
        sees, then its front surface."""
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
        if beneath is not None:
            beneath()
            self._cull_if(closed)

        key = self._front_program(shading)
        prog = self.progs[key]
        _set(prog, "u_view", view)
        _set(prog, "u_proj", proj)
        _set(prog, "u_model", np.eye(4))
        _set(prog, "u_view_to_world", camera.pose[:3, :3])
        _set(prog, "u_size", np.array([self.width, self.height], float))
        _set(prog, "u_ior", float(shading.ior))
        _set(prog, "u_reflectivity", float(shading.reflectivity))
        _set(prog, "u_reflection_step_m", REFLECTION_STEP_M)
        _set(prog, "u_beneath_box", np.array(self.beneath_box, float))
        _set(prog, "u_table_centre", view[:3, 3])   # the table's centre is the world origin
        for name, axis in (("u_table_x", 0), ("u_table_up", 2), ("u_table_y", 1)):
            _set(prog, name, view[:3, axis])
        _set(prog, "u_table_half_size_m", TABLE_HALF_SIZE_M)
        _set(prog, "u_table_radiance", lighting.table_radiance(self.env, self.table_albedo))
        self._lighting_uniforms(prog)
        _set(prog, "u_key_dir_view", view[:3, :3] @ lighting.key_dir_world(self.env, self.env_rotation))
        _set(prog, "u_key_highlight", tone_map(self.env.key_radiance, self.env.exposure * self.exposure_gain))
        _set(prog, "u_liquid_shininess", 180.0)
        _set(prog, "u_liquid_specular", 0.9)
        _set(prog, "u_liquid_class", float(VISIBLE_LIQUID))
        if shading.has_medium:
            _set(prog, "u_extinction", medium.extinction_per_m(shading.absorption_per_m, shading.scattering_per_m))
            _set(prog, "u_diffuse_albedo", medium.diffuse_reflectance(shading.absorption_per_m,
                                                                      shading.scattering_per_m, shading.ior))
        for i, (name, tex) in enumerate([("u_opaque_color", self.opaque_color),
                                         ("u_opaque_distance", self.opaque_distance),
                                         ("u_back", self.back), ("u_env", self.env_texture),
                                         ("u_opaque_irradiance", self.opaque_irradiance),
                                         ("u_beneath_color", self.beneath_color),
                                         ("u_beneath_distance", self.beneath_distance)]):
            tex.use(location=i)
            _set(prog, name, i)
        # The nearest surface of a closed mesh faces the camera; an open sheet (a clipped
        # surface) is drawn on both sides, whichever way it winds.
        self.front_fbo.use()
        ctx.cull_face = "back"
        self.liquid.draw(key)

    def _beneath_box(self, liquid: MeshData, view: np.ndarray, proj: np.ndarray) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) window pixels around the liquid's projection, BENEATH_MARGIN_PX
        wider (the whole image where part of it lies behind the camera); kept for the
        liquid pass's lookups."""
        v = np.asarray(liquid.vertices, np.float64)
        clip = np.hstack([v, np.ones((len(v), 1))]) @ (proj @ view).T
        size = np.array([self.width, self.height])
        if np.any(clip[:, 3] <= 1e-6):
            box = (0, 0, self.width, self.height)
        else:
            px = (clip[:, :2] / clip[:, 3:4] * 0.5 + 0.5) * size
            lo = np.clip(np.floor(px.min(axis=0)) - BENEATH_MARGIN_PX, 0, size).astype(int)
            hi = np.clip(np.ceil(px.max(axis=0)) + BENEATH_MARGIN_PX, 0, size).astype(int)
            box = (int(lo[0]), int(lo[1]), int(max(hi[0], lo[0] + 1)), int(max(hi[1], lo[1] + 1)))
        self.beneath_box = box
        return box

    def _submerged_share(self, ior: float) -> np.ndarray:
        """:func:`lighting.submerged_share` of the current environment (kept per IOR)."""
        kept = self._submerged
        if kept is None or kept[0] is not self.env or kept[1] != ior:
            kept = self._submerged = (self.env, ior, lighting.submerged_share(self.env, ior))
        return kept[2]

    def _front_program(self, shading: LiquidShading) -> str:
        """The key of the liquid program for ``shading`` (compiled on first use)."""
        flags = (shading.ior != 1.0, shading.reflectivity > 0.0, bool(shading.highlights), shading.has_medium)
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
        for name, c in self.containers.items():
            self.amodal_fbo.color_mask = AMODAL_MASKS[c.visible_class]
            self.amodal_fbo.use()  # moderngl applies a framebuffer's colour mask on use()
            _set(prog, "u_model", np.asarray(poses[name], float))
            c.gpu.draw("amodal")

    def render(self, camera: Camera, poses: dict[str, np.ndarray], liquid: MeshData | None,
               shading: LiquidShading, backdrop_distance_m: float, shadow_casters=None) -> FrameImages:
        """Render one frame. ``poses`` maps each container to its (4, 4) body -> world pose;
        ``liquid`` is the world-frame liquid surface (None or empty: no liquid, a negative);
        a video backdrop stands ``backdrop_distance_m`` in front of the camera (the
        environment's is beyond the table).
        ``shadow_casters``: the containers drawn into the shadow map (default: all; the
        liquid always casts its shadow)."""
        self._check_camera(camera)
        self._check_poses(poses)
        view, proj = camera.view(), self.projection(camera)
        has_liquid = liquid is not None and not liquid.empty
        if has_liquid:
            self.liquid.upload(liquid)
        casters = [n for n in self.containers if shadow_casters is None or n in shadow_casters]
        casts = has_liquid and (shading.ior != 1.0 or shading.has_medium)  # an index-matched clear liquid: none
        shadow = self._shadow_pass(poses, liquid if casts else None, casters)
        self.liquid_transmittance = shadows.liquid_transmittance(shading.ior, shading.absorption_per_m,
                                                                 shading.scattering_per_m)
        wet_ior = float(shading.ior) if has_liquid and shading.ior != 1.0 else None
        self._opaque_pass(self.opaque_fbo, camera, view, proj, poses, backdrop_distance_m, shadow, wet_ior=wet_ior)
        if has_liquid:
            self._beneath_box(liquid, view, proj)

            def beneath():  # within the liquid's box on screen: refraction reads the opaque pass outside it
                self._opaque_pass(self.beneath_fbo, camera, view, proj, poses, backdrop_distance_m, shadow,
                                  beneath=True, wet_ior=wet_ior)
            self._liquid_passes(camera, view, proj, shading, liquid.closed,
                                beneath if shading.ior != 1.0 else None)
        self._amodal_pass(view, proj, poses)

        h, w, fbo = self.height, self.width, self.opaque_fbo
        rgb = np.frombuffer(fbo.read(components=3, attachment=2, alignment=1), np.uint8)
        labels = np.frombuffer(fbo.read(components=4, attachment=3, alignment=1), np.uint8)
        depth = np.frombuffer(fbo.read(components=1, attachment=4, alignment=1, dtype="u2"), np.uint16)
        return FrameImages(rgb.reshape(h, w, 3), labels.reshape(h, w, 4), depth.reshape(h, w))

    def render_plain(self, camera: Camera, poses: dict[str, np.ndarray], liquid: MeshData | None,
                     backdrop_distance_m: float) -> np.ndarray:
        """A plain one-pass colour render of the same scene (the liquid drawn as an opaque
        lit surface, no shadows), read back as (H, W, 3) uint8: the baseline of
        ``bench/bench_render.py``."""
        self._check_camera(camera)
        self._check_poses(poses)
        has_liquid = liquid is not None and not liquid.empty
        if has_liquid:
            self.liquid.upload(liquid)
        shadow = self._shadow_pass(poses, None, [])  # an empty map: nothing shadowed
        self._opaque_pass(self.plain_fbo, camera, camera.view(), self.projection(camera), poses,
                          backdrop_distance_m, shadow, plain_liquid=has_liquid)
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
