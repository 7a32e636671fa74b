"""The pourers and targets: procedural containers of real size, or a user's mesh file.

Every container is a watertight mesh in its own body frame: metres, z up, the base
centre at the origin (a user mesh's: under the middle of its opening), standing on
z = 0, pouring toward +x (a mug's handle points to -x). Its cavity is known: in closed
form for the procedural ones (`RevolvedCavity`), by voxels for a user mesh
(`VoxelCavity`).

Sizes follow the authors' scene (a cup 1.3 units tall of radius 0.5, its inside about
0.8 units across), scaled to a tumbler of 8 cm outer diameter. The walls are 8 mm (the
mug's 7 mm), as thick as the paper's cup's at that scale: more than a cell of the
coarsest grid preset (6.4 mm), which they must be to hold water when tilted (see
``pourgen.sim.pour.PRESETS``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Union

import numpy as np
import trimesh

from pourgen.errors import UserError
from pourgen.geometry.cavity import VoxelCavity
from pourgen.geometry.revolve import RevolvedCavity, lip_arc, revolve
from pourgen.mesh_file import MESH_SUFFIXES, load_mesh
from pourgen.variants import container_name

Cavity = Union[RevolvedCavity, VoxelCavity]

ROLES = ("pourer", "target")


@dataclass(frozen=True, eq=False)
class Container:
    """A container ready for a scene.

    role: "pourer" or "target" (the name it has in a SimulationRecord).
    kind: what it is ("cup", "bowl", ... or the user file's stem).
    mesh: watertight trimesh, body frame (metres, z up, base centre at the origin).
    cavity: where liquid stays when upright; ``contains`` takes (N, 3) body-frame points.
    lip_m: (3,) the point of the lip facing +x, about which a pourer turns (body frame).
    """

    role: str
    kind: str
    mesh: trimesh.Trimesh
    cavity: Cavity
    lip_m: np.ndarray

    @property
    def inner_volume_m3(self) -> float:
        return self.cavity.volume_m3

    @property
    def inner_radius_m(self) -> float:
        """Largest radius of the cavity (m)."""
        return self.cavity.max_radius_m

    @property
    def inner_height_m(self) -> float:
        """Cavity depth from its floor to the lip's crest (m)."""
        return self.cavity.rim_z_m - self.cavity.floor_z_m

    def fill_level_z_m(self, fraction: float) -> float:
        """Body-frame height of the level surface when ``fraction`` of the cavity is full."""
        if not 0.0 <= fraction <= 1.0:
            raise UserError(f"fill fraction {fraction} outside [0, 1]")
        return self.cavity.height_for_volume(fraction * self.cavity.volume_m3)


def _quarter_ellipse(
    centre_rz: tuple[float, float], a_r: float, b_z: float, phi0: float, phi1: float, n: int
) -> np.ndarray:
    """Points (centre_r + a sin phi, centre_z - b cos phi): a bowl wall rising from its floor."""
    phi = np.linspace(phi0, phi1, n)
    return np.stack([centre_rz[0] + a_r * np.sin(phi), centre_rz[1] - b_z * np.cos(phi)], axis=1)


def _fillet(corner_rz: tuple[float, float], radius: float, n: int = 4) -> np.ndarray:
    """Round the outer base corner at (R, 0): from (R - radius, 0) to (R, radius)."""
    r, z = corner_rz
    a = np.linspace(-0.5 * np.pi, 0.0, n)
    return np.stack([r - radius + radius * np.cos(a), z + radius + radius * np.sin(a)], axis=1)


def _build(
    role: str, kind: str, outer: np.ndarray, r_top_outer: float, r_top_inner: float,
    z_top: float, inner_down: np.ndarray, extra: list[trimesh.Trimesh] | None = None,
) -> Container:
    """Assemble profile -> mesh and cavity.

    outer: (A, 2) from the bottom pole up to (r_top_outer, z_top);
    inner_down: (B, 2) from (r_top_inner, z_top) down to the floor's pole (0, z_floor).
    """
    arc = lip_arc(r_top_outer, r_top_inner, z_top)
    profile = np.vstack([outer, arc[1:-1], inner_down])
    body = revolve(profile)
    wall = np.vstack([inner_down[::-1][1:], arc[::-1][1 : len(arc) // 2 + 1]])
    cavity = RevolvedCavity(wall, lip_z_m=z_top)
    mesh = trimesh.util.concatenate([body] + (extra or [])) if extra else body
    lip = np.array([r_top_outer, 0.0, float(arc[:, 1].max())])  # outer edge, at the crest's height
    return Container(role=role, kind=kind, mesh=mesh, cavity=cavity, lip_m=lip)


def _tumbler(role: str, kind: str, radius: float, height: float, wall: float, base: float,
             extra: list[trimesh.Trimesh] | None = None) -> Container:
    """A straight-sided cylinder with a flat floor, crest at ``height``."""
    z_top = height - 0.5 * wall
    outer = np.vstack([[[0.0, 0.0]], _fillet((radius, 0.0), 0.003), [[radius, z_top]]])
    inner = np.array([[radius - wall, z_top], [radius - wall, base], [0.0, base]])
    return _build(role, kind, outer, radius, radius - wall, z_top, inner, extra)


def cup(role: str = "pourer") -> Container:
    """A tumbler: 8 cm across, 10.4 cm tall, 8 mm walls; inside 6.4 cm x 9.4 cm (303 mL)."""
    return _tumbler(role, "cup", radius=0.040, height=0.104, wall=0.008, base=0.010)


def mug_handle(body_radius: float, gap: float = 0.0003) -> trimesh.Trimesh:
    """A D-shaped handle on the -x side: an elliptic tube swept over a half ellipse.

    Its ends are shaped onto the cylinder r = body_radius + gap, so the handle is its own
    closed shell that touches the body without overlapping it (the union stays a valid
    solid for parity voxelisation and its volume adds up).
    """
    reach, half_h, z_c = 0.030, 0.026, 0.050
    t_r, t_y = 0.006, 0.008  # tube half-thickness in the handle's plane and across it
    s = np.linspace(0.0, np.pi, 25)
    centre = np.stack([-body_radius - reach * np.sin(s), np.zeros_like(s), z_c + half_h * np.cos(s)], 1)
    tangent = np.stack([-reach * np.cos(s), np.zeros_like(s), -half_h * np.sin(s)], 1)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.stack([tangent[:, 2], np.zeros_like(s), -tangent[:, 0]], 1)
    a = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    rings = (
        centre[:, None, :]
        + t_r * np.cos(a)[None, :, None] * normal[:, None, :]
        + t_y * np.sin(a)[None, :, None] * np.array([0.0, 1.0, 0.0])
    )
    for end in (0, -1):  # project the end rings onto the body's surface (+ gap)
        y = rings[end, :, 1]
        rings[end, :, 0] = -np.sqrt((body_radius + gap) ** 2 - y**2)
    n_s, n_a = rings.shape[:2]
    verts = np.vstack([rings.reshape(-1, 3), rings[0].mean(0), rings[-1].mean(0)])
    verts[-2, 0] = verts[-1, 0] = -(body_radius + gap)
    j, jn = np.arange(n_a), (np.arange(n_a) + 1) % n_a
    faces = []
    for i in range(n_s - 1):
        a0, b0, c0, d0 = i * n_a + j, i * n_a + jn, (i + 1) * n_a + j, (i + 1) * n_a + jn
        faces += [np.stack([a0, b0, d0], 1), np.stack([a0, d0, c0], 1)]
    start, stop = len(verts) - 2, len(verts) - 1
    faces.append(np.stack([np.full(n_a, start), jn, j], 1))
    last = (n_s - 1) * n_a
    faces.append(np.stack([np.full(n_a, stop), last + j, last + jn], 1))
    handle = trimesh.Trimesh(verts, np.vstack(faces), process=True)
    trimesh.repair.fix_normals(handle)
    if handle.volume < 0:
        handle.invert()
    return handle


def mug(role: str = "pourer") -> Container:
    """A mug: 8.4 cm across, 9.6 cm tall, 7 mm walls, a handle; inside 7 cm x 8.7 cm (336 mL)."""
    radius = 0.042
    return _tumbler(role, "mug", radius=radius, height=0.096, wall=0.007, base=0.009,
                    extra=[mug_handle(radius)])


def bottle(role: str = "pourer") -> Container:
    """A bottle: body 7.2 cm across, a shoulder, a neck 4.4 cm across with a 2.8 cm mouth, 22.5 cm tall.

    Walls 8 mm measured across (about 7 mm normal to the shoulder); inside 402 mL.
    """
    r_body, r_neck, wall, base = 0.036, 0.022, 0.008, 0.010
    z_sh0, z_sh1, height = 0.140, 0.185, 0.225
    z_top = height - 0.5 * wall
    # shoulder: a cosine blend from the body's radius to the neck's
    u = np.linspace(0.0, 1.0, 10)
    blend = 0.5 - 0.5 * np.cos(np.pi * u)
    shoulder_r = r_body + (r_neck - r_body) * blend
    shoulder_z = z_sh0 + (z_sh1 - z_sh0) * u
    outer = np.vstack([
        [[0.0, 0.0]], _fillet((r_body, 0.0), 0.004),
        np.stack([shoulder_r, shoulder_z], 1), [[r_neck, z_top]],
    ])
    # the inner shoulder sits lower than the outer by the wall, keeping it thick where it slopes
    inner_up = np.vstack([
        [[0.0, base], [r_body - wall, base]],
        np.stack([shoulder_r - wall, shoulder_z - 0.6 * wall], 1),
        [[r_neck - wall, z_top]],
    ])
    return _build(role, "bottle", outer, r_neck, r_neck - wall, z_top, inner_up[::-1])


def bowl(role: str = "target") -> Container:
    """A round bowl: 17 cm across, 7.4 cm tall, 8 mm walls, an 8 cm flat foot (1.0 L)."""
    wall, z_top = 0.008, 0.070
    outer = np.vstack([[[0.0, 0.0]], _quarter_ellipse((0.040, z_top), 0.045, z_top, 0.0, np.pi / 2, 14)])
    inner = _quarter_ellipse((0.040, z_top), 0.045 - wall, z_top - wall, 0.0, np.pi / 2, 14)
    inner_down = np.vstack([inner[::-1], [[0.0, wall]]])
    return _build(role, "bowl", outer, 0.085, 0.085 - wall, z_top, inner_down)


def dog_dish(role: str = "target") -> Container:
    """A heavy dog dish: 21 cm across its flared base, 6 cm tall, a 15 cm well 5 cm deep (0.74 L)."""
    z_top, floor = 0.055, 0.010
    outer = np.array([[0.0, 0.0], [0.101, 0.0], [0.105, 0.004], [0.085, z_top]])
    inner_down = np.array([[0.075, z_top], [0.060, floor], [0.0, floor]])
    return _build(role, "dog-dish", outer, 0.085, 0.075, z_top, inner_down)


def fruit_bowl(role: str = "target") -> Container:
    """A wide fruit bowl on a foot: 23 cm across, 9.4 cm tall, 8 mm walls (2.0 L)."""
    wall, z_top, foot_r = 0.008, 0.090, 0.050
    centre, a = (0.040, z_top), 0.075
    phi_foot = np.arcsin((foot_r - centre[0]) / a)
    shell = _quarter_ellipse(centre, a, a, phi_foot, np.pi / 2, 14)
    outer = np.vstack([[[0.0, 0.0], [foot_r, 0.0]], shell])
    inner = _quarter_ellipse(centre, a - wall, a - wall, 0.0, np.pi / 2, 14)
    inner_down = np.vstack([inner[::-1], [[0.0, inner[0, 1]]]])
    return _build(role, "fruit-bowl", outer, 0.040 + a, 0.040 + a - wall, z_top, inner_down)


BUILDERS = {
    "cup": cup, "bottle": bottle, "mug": mug,
    "bowl": bowl, "dog-dish": dog_dish, "fruit-bowl": fruit_bowl,
}


#: the extent (m) a container's mesh may have: a smaller one is a few cells of the coarse
#: grids, a larger one makes a pour domain many times the built-ins' (the largest, the
#: bottle over the fruit bowl, is 0.45 x 0.30 x 0.58 m)
MESH_SIZE_M = (0.02, 0.6)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _load_mesh_file(path: Path, scale: float) -> trimesh.Trimesh:
    """The closed mesh of ``path`` in metres, z up, standing on z = 0, centred on its
    bounding box in x and y; a UserError saying why it cannot be a container."""
    try:
        loaded = load_mesh(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for unreadable files (and ours, files named outside)
        raise UserError(f"cannot read mesh {path}: {_first_line(exc)}") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise UserError(f"cannot read mesh {path}: it holds no triangles")
    mesh = loaded.copy()
    if path.suffix.lower() in (".glb", ".gltf"):  # glTF is y-up; ours is z-up
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    mesh.apply_scale(scale)
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)  # (closes only holes of one triangle or quad)
    if not mesh.is_watertight:
        raise UserError(f"mesh {path} is not watertight: a container is a closed solid whose walls have a "
                        "thickness (an open sheet of faces holds no liquid); close its holes")
    if mesh.volume < 0:
        mesh.invert()
    lo, hi = mesh.bounds
    size = float((hi - lo).max())
    if size > MESH_SIZE_M[1]:
        raise UserError(f"mesh {path} is {size:.4g} m across at scale {scale:g}: too big for the pour's domain "
                        f"(containers are at most {MESH_SIZE_M[1]:g} m; a file in millimetres takes scale 0.001)")
    if size < MESH_SIZE_M[0]:
        raise UserError(f"mesh {path} is {size:.4g} m across at scale {scale:g}: too small for the grid "
                        f"(containers are at least {MESH_SIZE_M[0]:g} m; the file must be in metres times the scale)")
    mesh.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return mesh


def _cavity_of(mesh: trimesh.Trimesh, path: Path) -> VoxelCavity:
    """The user mesh's cavity (:class:`VoxelCavity`), or a UserError when it holds no pour."""
    cavity = VoxelCavity.from_mesh(mesh)
    if cavity.volume_m3 > 0.0:
        return cavity
    if cavity.sealed_m3 > 0.0:
        raise UserError(f"mesh {path} is a closed body: its hollow ({cavity.sealed_m3 * 1e6:.3g} mL) has no "
                        "opening at the top, so it cannot be filled or poured from")
    raise UserError(f"mesh {path} holds no liquid standing upright: no opening at its top leads into a hollow "
                    "(a solid, or a hollow that drains out below); a container's opening points up (+z, glTF's +y)")


def _lip_of(mesh: trimesh.Trimesh) -> np.ndarray:
    """The +x-most point of the top rim (vertices within 2 % of the height from the top)."""
    v = mesh.vertices
    top = v[:, 2].max()
    near = v[v[:, 2] >= top - 0.02 * (top - v[:, 2].min())]
    return np.array([near[:, 0].max(), 0.0, top])


def load_container(path_or_name: str | Path, role: str, scale: float = 1.0) -> Container:
    """A container for ``role`` ("pourer" or "target").

    path_or_name: a built-in kind (cup, bottle, mug, bowl, dog-dish, fruit-bowl) or a mesh
    file (OBJ, PLY, GLB/glTF, STL). A mesh file is a closed solid whose walls have a
    thickness, in metres times ``scale``, z up (glTF's y up is turned), its opening up and
    the side it pours over toward +x (a handle toward -x). It is stood on z = 0 and moved
    in x and y so that the middle of its opening is at the origin (the built-ins' base
    centre); its cavity is found by voxels (:mod:`pourgen.geometry.cavity`). ``scale``
    is ignored for a built-in. Its ``kind`` (the name in sim ids) is
    :func:`pourgen.variants.container_name` of ``path_or_name``.
    """
    if role not in ROLES:
        raise UserError(f"container role {role!r}: one of {', '.join(ROLES)}")
    name = str(path_or_name)
    if name in BUILDERS:
        return BUILDERS[name](role)
    path = Path(name)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise UserError(
            f"container {name!r}: a built-in ({', '.join(BUILDERS)}) or a mesh file "
            f"({', '.join(MESH_SUFFIXES)})"
        )
    if not path.is_file():
        raise UserError(f"mesh file {path} does not exist")
    if not scale > 0:
        raise UserError(f"mesh scale {scale} must be > 0")
    mesh = _load_mesh_file(path, scale)
    cavity = _cavity_of(mesh, path)
    shift = np.append(-cavity.opening_centre_m(), 0.0)
    mesh.apply_translation(shift)
    cavity = dataclasses.replace(cavity, origin_m=cavity.origin_m + shift)
    return Container(role=role, kind=container_name(name), mesh=mesh, cavity=cavity, lip_m=_lip_of(mesh))
