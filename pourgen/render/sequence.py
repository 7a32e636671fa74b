"""Render one sequence of a SimulationRecord into a RenderRecord: rgb, labels, depth,
preview, meta (the files' layouts: :mod:`pourgen.records`).

The render jobs of ``pourgen generate`` and ``pourgen render`` (:mod:`pourgen.pipeline`)
call :func:`render_record` with the variables their job's seed draws, so any sequence
can be redone alone and comes out byte-identical. The simulation folder is only read.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from pourgen.records import DEPTH_DOC, LABEL_VALUES, prepare_record_dir, write_meta
from pourgen.records.media import FrameWriter, Mp4Writer
from pourgen.render import environments, textures
from pourgen.render.assets import TABLES
from pourgen.render.backdrop import VIDEO_FPS, BackdropMotion, background_video
from pourgen.render.camera import Camera, orbit_pose
from pourgen.render.renderer import LiquidShading, Renderer
from pourgen.render.scene import CONTAINER_CLASSES, SimulationScene
from pourgen.render.variables import RenderVariables

# Container textures wrap twice around the axis and repeat every 12.5 cm of height: at
# 400x300 a 128-px texture then maps about 1-2 texels to a pixel (no mip-maps needed).
TEXTURE_TILES = (2.0, 8.0)


def preview_frame(rgb: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """rgb beside the labels drawn for people: amodal masks as colours (R pourer, G target,
    B liquid), dimmed to 40 % where the object is hidden. (H, 2W, 3) uint8."""
    masks = labels[..., :3]
    on_top = labels[..., 3:4] == np.arange(1, 4, dtype=np.uint8)  # (H, W, 3): channel c visible
    return np.hstack([rgb, np.where(on_top, masks, masks // 5 * 2)])


def render_sequence(renderer: Renderer, scene: SimulationScene, variables: RenderVariables, out_dir: Path,
                    frame_stride: int = 1, progress: bool = False, desc: str = "") -> dict[str, Any]:
    """Render every ``frame_stride``-th frame of ``scene`` into ``out_dir`` (rgb/, labels/,
    depth/, preview.mp4); returns the meta entries describing the camera and frames."""
    from tqdm import tqdm

    width, height = renderer.width, renderer.height
    v = variables.view
    target = scene.look_at_m()
    camera = Camera(width, height, variables.hfov_deg, orbit_pose(target, v.azimuth_deg, v.pitch_deg, v.distance_m))
    backdrop_m = scene.backdrop_distance_m(v.distance_m)
    renderer.clear_containers()
    for name, mesh in scene.containers.items():
        spec = variables.pourer_texture if name == "pourer" else variables.target_texture
        renderer.set_container(name, mesh, textures.texture_image(spec, name), CONTAINER_CLASSES[name], TEXTURE_TILES,
                               textures.container_material(spec))
    renderer.set_table(textures.table_texture(variables.table), textures.TABLE_MATERIALS[TABLES[variables.table]])
    renderer.set_environment(environments.environment(variables.environment))
    video = background_video(variables.background_video)
    shading = LiquidShading(variables.ior, variables.reflectivity, variables.highlights,
                            variables.absorption_per_m, variables.scattering_per_m)
    exposure = 2.0 ** variables.exposure_ev

    sim_frames = list(range(0, scene.frames, frame_stride))

    def inputs(sim_frame: int):
        """The backdrop (motion overlay or video frame) and liquid mesh of a frame (read
        ahead on a thread)."""
        video_frame = round(sim_frame * VIDEO_FPS / scene.fps)  # the backdrop runs in real time
        backdrop = video.overlay(video_frame) if isinstance(video, BackdropMotion) else video.frame(video_frame)
        return backdrop, None if variables.negative else scene.liquid(sim_frame)

    preview = Mp4Writer(out_dir / "preview.mp4", scene.fps / frame_stride, quality=7, fast=True)
    writer = FrameWriter(out_dir)
    reader = ThreadPoolExecutor(max_workers=1)
    try:
        ahead = reader.submit(inputs, sim_frames[0]) if sim_frames else None
        for k, sim_frame in enumerate(tqdm(sim_frames, desc=desc, unit="frame", disable=not progress, leave=False)):
            backdrop, liquid = ahead.result()
            if k + 1 < len(sim_frames):
                ahead = reader.submit(inputs, sim_frames[k + 1])
            t_s = sim_frame / scene.fps
            if isinstance(video, BackdropMotion):
                renderer.set_backdrop_overlay(backdrop)
                renderer.set_light(variables.environment_rotation_deg + video.rotation_deg(t_s),
                                   exposure * video.gain(t_s))
            else:
                renderer.set_backdrop_image(backdrop)
                renderer.set_light(variables.environment_rotation_deg, exposure)
            images = renderer.render(camera, scene.frame_poses(sim_frame), liquid, shading, backdrop_m)
            writer.write(k, images)
            preview.add(preview_frame(images.rgb, images.labels))
    finally:
        reader.shutdown(wait=True, cancel_futures=True)
        preview.close()
        writer.close()
    return {
        "frames": len(sim_frames),
        "sim_frames": sim_frames,
        "frame_stride": frame_stride,
        "fps": scene.fps / frame_stride,
        "intrinsics": camera.intrinsics(),
        "camera_poses": [camera.pose.tolist()] * len(sim_frames),
        "look_at_m": target.tolist(),
        "backdrop_distance_m": backdrop_m,
    }


def render_record(renderer: Renderer, scene: SimulationScene, record: Path, variables: RenderVariables, *,
                  seed: int, index: int, frame_stride: int = 1, progress: bool = False,
                  extra_meta: dict[str, Any] | None = None) -> Path:
    """Render one sequence into the RenderRecord folder ``record`` (its name is the render
    id), replacing an incomplete one; meta.json is written last. Returns ``record``."""
    import os

    started = time.perf_counter()
    prepare_record_dir(record)
    written = render_sequence(renderer, scene, variables, record, frame_stride, progress, desc=record.name)
    write_meta(record, {
        "render_id": record.name, "sim_id": scene.sim_id,
        "sim_path": os.path.relpath(scene.record.path.resolve(), record.resolve()),
        "seed": seed, "index": index, "negative": variables.negative,
        "variables": variables.as_meta(), "width": renderer.width, "height": renderer.height, **written,
        "label_values": LABEL_VALUES, "depth": DEPTH_DOC,
        "renderer": renderer.ctx.info.get("GL_RENDERER", "unknown"),
        "wall_time_s": time.perf_counter() - started, **(extra_meta or {}),
    })
    return record
