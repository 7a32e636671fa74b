"""The renderer's GPU resources: a mesh's buffers and vertex arrays, and its textures,
each kind of texture stored and sampled by one row of :data:`TEXTURE_POLICY`.

A texture is named by its :class:`Texture` kind (and, for a container's, the
container's name), so a misspelt kind is an error, not a new texture.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from pourgen.render.meshes import MeshData

GL_SRGB8_ALPHA8 = 0x8C43


class Texture(Enum):
    """What a texture is for: what it shows decides how it is stored and sampled."""

    TABLE = "table"                # the table top, tiled
    CONTAINER = "container"        # a container's print, wrapped about its axis
    PLAIN_LIQUID = "plain_liquid"  # the liquid drawn as an opaque surface (the plain baseline)
    BACKDROP = "backdrop"          # a background-video frame, shown as it is
    OVERLAY = "overlay"            # RGBA moving objects over the environment backdrop


@dataclass(frozen=True)
class TexturePolicy:
    """How a texture kind is stored and sampled: ``channels`` of the image it takes (3
    RGB, 4 RGBA); ``srgb``: an albedo, decoded to linear by the sampler (stored RGBA, as
    the sRGB format is, and four bytes a texel sample faster in llvmpipe than three) or
    else display values shown as they are; ``repeat``: tiled (else clamped at its edges);
    ``mipmaps``: mip-mapped (it recedes to the horizon; building them is slow on llvmpipe,
    so an unchanged image keeps the ones built)."""

    channels: int
    srgb: bool
    repeat: bool
    mipmaps: bool = False


# Container textures are small enough for their size on screen (see ``textures``), which
# keeps llvmpipe fast without mip-maps; a video frame, new every frame, is shown as it is.
TEXTURE_POLICY = {
    Texture.TABLE: TexturePolicy(channels=3, srgb=True, repeat=True, mipmaps=True),
    Texture.CONTAINER: TexturePolicy(channels=3, srgb=True, repeat=True),
    Texture.PLAIN_LIQUID: TexturePolicy(channels=3, srgb=True, repeat=True),
    Texture.BACKDROP: TexturePolicy(channels=3, srgb=False, repeat=False),
    Texture.OVERLAY: TexturePolicy(channels=4, srgb=True, repeat=False),
}


def texture_bytes(kind: Texture, image: np.ndarray) -> np.ndarray:
    """``image`` (H, W, C) as a texture of ``kind`` stores it: (H, W, 3 or 4) uint8, top row first."""
    policy = TEXTURE_POLICY[kind]
    image = np.ascontiguousarray(np.asarray(image)[..., :policy.channels], dtype=np.uint8)
    if policy.srgb and image.shape[-1] == 3:
        image = np.concatenate([image, np.full_like(image[..., :1], 255)], axis=-1)
    return image


class Textures:
    """The textures of one GL context by kind and name (a container's name; "" for the
    others), made on first upload and remade when an image's size changes."""

    def __init__(self, ctx):
        import moderngl

        self.ctx, self.mgl = ctx, moderngl
        self._textures: dict[tuple[Texture, str], object] = {}
        self._mipmapped: dict[tuple[Texture, str], np.ndarray] = {}

    def get(self, kind: Texture, name: str = ""):
        """The texture of ``kind`` (and ``name``); a KeyError before its first upload."""
        return self._textures[(kind, name)]

    def upload(self, kind: Texture, image: np.ndarray, name: str = "") -> None:
        """Upload ``image`` (H, W, C) uint8, top row first, as the texture of ``kind`` and ``name``."""
        policy, slot = TEXTURE_POLICY[kind], (kind, name)
        image = texture_bytes(kind, image)
        if policy.mipmaps and slot in self._mipmapped and np.array_equal(self._mipmapped[slot], image):
            return  # keep the mip-maps already built
        h, w, components = image.shape
        tex = self._textures.get(slot)
        if tex is None or tex.size != (w, h):
            if tex is not None:
                tex.release()
            tex = self.ctx.texture((w, h), components, alignment=1,
                                   internal_format=GL_SRGB8_ALPHA8 if policy.srgb else None)
            tex.repeat_x = tex.repeat_y = policy.repeat
            self._textures[slot] = tex
        tex.write(image.tobytes())
        if policy.mipmaps:
            self._mipmapped[slot] = image.copy()
            tex.build_mipmaps()
            tex.filter = (self.mgl.LINEAR_MIPMAP_NEAREST, self.mgl.LINEAR)
        else:
            tex.filter = (self.mgl.LINEAR, self.mgl.LINEAR)


class GpuMesh:
    """Vertex and index buffers of one mesh with a vertex array per program (made on first
    use); buffers are reused (and grown when needed) when the mesh changes every frame."""

    def __init__(self, ctx, programs):
        self.ctx, self.programs = ctx, programs
        self.vbo = self.ibo = self.sky = None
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

    def upload_sky(self, sky: np.ndarray) -> None:
        """Per-vertex sky light (V, 7) float32 (irradiance, open share; the irradiance under a
        level liquid surface) for programs that read ``in_sky`` (and ``in_sky_wet``)."""
        data = np.ascontiguousarray(sky, dtype="f4").tobytes()
        if self.sky is None:
            self.sky = self.ctx.buffer(data)
        else:
            self.sky.write(data)

    def draw(self, key) -> None:
        """Draw with program ``key`` of the renderer's programs."""
        if not self.count:
            return
        vao = self.vaos.get(key)
        if vao is None:
            prog = self.programs[key]
            attrs = [a for a in ("in_position", "in_normal") if prog.get(a, None) is not None]
            fmt = "3f 3f" if "in_normal" in attrs else "3f 12x"
            content = [(self.vbo, fmt, *attrs)]
            if prog.get("in_sky_wet", None) is not None:
                content.append((self.sky, "4f 3f", "in_sky", "in_sky_wet"))
            elif prog.get("in_sky", None) is not None:
                content.append((self.sky, "4f 12x", "in_sky"))
            vao = self.vaos[key] = self.ctx.vertex_array(prog, content, self.ibo, 4)
        vao.render(vertices=self.count)

    def release(self) -> None:
        for vao in self.vaos.values():
            vao.release()
        for buf in (self.vbo, self.ibo, self.sky):
            if buf is not None:
                buf.release()
        self.vaos, self.vbo, self.ibo, self.sky = {}, None, None, None
