"""Render throughput at 400x300 on this machine's GL (llvmpipe on a CPU).

Three figures from one run over the same scene (the synthetic pour of
``pourgen.render.synthetic``: a cup tipping into a bowl, liquid surfaces marched at 2.5 mm
like the solver's quick preset, 9k-25k triangles; 30 frames, replayed; the "city"
environment, its backdrop with moving objects and a pan):
- the full per-frame set: the key light's shadow map, rgb with environment light, shadows
  and the refracting liquid + labels + depth, rendered and read back (frames per second);
- the same with the three PNGs per frame written (as ``render_simulation`` writes them);
- a plain one-pass colour render of the same scene (same shaders, no shadow map, the
  liquid opaque), read back: the baseline;
- the full per-frame set with a turbid liquid (whole milk: Beer-Lambert absorption and
  the diffuse scattering term, ``pourgen.render.medium``) against clear water, same run.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np  # noqa: E402
from results_io import record, results_path_from_args  # noqa: E402

from pourgen.liquids import LIQUIDS  # noqa: E402
from pourgen.render import backdrop, environments, textures  # noqa: E402
from pourgen.render.camera import Camera, orbit_pose  # noqa: E402
from pourgen.render.renderer import LiquidShading, Renderer  # noqa: E402
from pourgen.render.scene import CONTAINER_CLASSES, SimulationScene  # noqa: E402
from pourgen.render.sequence import TEXTURE_TILES, FrameWriter  # noqa: E402
from pourgen.render.synthetic import write_synthetic_simulation  # noqa: E402
from pourgen.variants import VIEWPOINTS  # noqa: E402

WIDTH, HEIGHT, FRAMES, REPEATS = 400, 300, 30, 8


def main() -> None:
    results, _, _ = results_path_from_args()
    with tempfile.TemporaryDirectory() as tmp:
        scene = SimulationScene(write_synthetic_simulation(Path(tmp) / "sim", frames=FRAMES))
        liquids = [scene.liquid(k) for k in range(FRAMES)]
        poses = [scene.frame_poses(k) for k in range(FRAMES)]
        motion = backdrop.BackdropMotion(3)
        backdrops = [motion.overlay(k) for k in range(FRAMES)]
        view = VIEWPOINTS[10]
        camera = Camera(WIDTH, HEIGHT, 49.1, orbit_pose(scene.look_at_m(), view.azimuth_deg, view.pitch_deg,
                                                      view.distance_m))
        backdrop_m = scene.backdrop_distance_m(view.distance_m)
        renderer = Renderer(WIDTH, HEIGHT)
        for name, mesh in scene.containers.items():
            renderer.set_container(name, mesh, textures.container_texture(name, 1), CONTAINER_CLASSES[name],
                                   TEXTURE_TILES, textures.container_material(1))
        renderer.set_table(textures.table_texture(0), textures.TABLE_MATERIALS["wood"])
        renderer.set_environment(environments.environment("city"))  # a sun: sharp shadows
        shading = LiquidShading(1.33, 0.2)
        milk = LIQUIDS["milk"]
        turbid = LiquidShading(milk.ior, 0.2, True, milk.absorption_per_m, milk.scattering_per_m)

        def full(k: int):
            renderer.set_backdrop_overlay(backdrops[k])
            renderer.set_light(30.0 + motion.rotation_deg(k / 30.0), motion.gain(k / 30.0))
            return renderer.render(camera, poses[k], liquids[k], shading, backdrop_m)

        def full_milk(k: int):
            renderer.set_backdrop_overlay(backdrops[k])
            renderer.set_light(30.0 + motion.rotation_deg(k / 30.0), motion.gain(k / 30.0))
            return renderer.render(camera, poses[k], liquids[k], turbid, backdrop_m)

        def plain(k: int):
            renderer.set_backdrop_overlay(backdrops[k])
            renderer.set_light(30.0 + motion.rotation_deg(k / 30.0), motion.gain(k / 30.0))
            return renderer.render_plain(camera, poses[k], liquids[k], backdrop_m)

        writer = FrameWriter(Path(tmp) / "out")

        def full_png(k: int):
            writer.write(k, full(k))

        steps = {"full": full, "plain": plain, "full_png": full_png, "full_milk": full_milk}
        wall: dict[str, list[float]] = {name: [] for name in steps}
        cpu: dict[str, list[float]] = {name: [] for name in steps}  # all threads, llvmpipe's too
        main: dict[str, list[float]] = {name: [] for name in steps}  # this thread: Python, GL front end
        for step in steps.values():  # warm up: shader compilation, buffer growth
            for k in range(FRAMES):
                step(k)
        writer.close()
        # The machine may be shared: the modes take turns, one replay of the 30 frames each,
        # and the best turn of each counts (the least disturbed by other work).
        for _ in range(REPEATS):
            for name, step in steps.items():
                if name == "full_png":
                    writer = FrameWriter(Path(tmp) / "out")
                start, cpu_start, main_start = time.perf_counter(), time.process_time(), time.thread_time()
                for k in range(FRAMES):
                    step(k)
                if name == "full_png":
                    writer.close()
                wall[name].append((time.perf_counter() - start) / FRAMES)
                cpu[name].append((time.process_time() - cpu_start) / FRAMES * 1e3)
                main[name].append((time.thread_time() - main_start) / FRAMES * 1e3)
        full_s, plain_s, png_s, milk_s = (min(wall[name]) for name in ("full", "plain", "full_png", "full_milk"))
        cpu_ms = {name: min(values) for name, values in cpu.items()}
        main_ms = {name: min(values) for name, values in main.items()}
        triangles = int(np.mean([len(m.faces) for m in liquids]))
        gl = renderer.ctx.info.get("GL_RENDERER", "?")
        renderer.release()
    load = os.getloadavg()[0]
    print(f"{gl}, {WIDTH}x{HEIGHT}, liquid ~{triangles} triangles, best of {REPEATS} turns of {FRAMES} "
          f"frames per mode, {os.cpu_count()} cores, load average {load:.1f}")
    for label, name, seconds in (("full set (rgb+labels+depth, read back)", "full", full_s),
                                 ("full set + 3 PNG writes", "full_png", png_s),
                                 ("plain one-pass colour render", "plain", plain_s),
                                 ("full set, turbid liquid (milk)", "full_milk", milk_s)):
        print(f"{label:40s} {1 / seconds:6.1f} fps  {seconds * 1e3:6.2f} ms wall  {cpu_ms[name]:6.2f} ms CPU "
              f"({main_ms[name]:.2f} on the main thread)")
    print(f"full / plain frame time: {full_s / plain_s:.2f}")
    print(f"turbid (milk) / clear water frame rate: {full_s / milk_s:.2f}")
    where = (f"{WIDTH}x{HEIGHT}, {gl}, liquid ~{triangles} triangles, load average {load:.1f} on "
             f"{os.cpu_count()} cores, {cpu_ms['full']:.1f} ms CPU per frame")
    record(results, {
        "render_full_fps": (1 / full_s, "fps", f"rgb with refracting liquid + labels + depth, read back; {where}"),
        "render_full_vs_plain_ratio": (full_s / plain_s, "ratio (frame time)",
                                       f"plain one-pass colour render of the same scene, same run "
                                       f"({1 / plain_s:.0f} fps)"),
        "render_turbid_vs_clear_fps_ratio": (full_s / milk_s, "ratio (frame rate)",
                                             f"the full set with whole milk (absorption and scattering) over "
                                             f"clear water, same run ({1 / milk_s:.1f} against {1 / full_s:.1f} fps)"),
        "render_full_with_png_fps": (1 / png_s, "fps", "the full set plus writing its 3 PNGs per frame "
                                     "(2 writer threads, as render_simulation)"),
        "render_full_cpu_ms": (cpu_ms["full"], "ms CPU per frame",
                               "CPU time of all the process's threads (llvmpipe's too) per full-set frame; "
                               "it never waits on anything else, so alone on the machine a frame takes at "
                               f"most this long (main thread {main_ms['full']:.1f} ms)"),
    })


if __name__ == "__main__":
    main()
