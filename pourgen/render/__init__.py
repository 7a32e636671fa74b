"""Headless rendering of SimulationRecords into RenderRecords.

moderngl on an EGL context (Mesa llvmpipe on a CPU, the vendor driver on a GPU), with
our own shaders: the liquid is fully transparent, seen only through refraction at its
front and back surfaces, Fresnel reflection of an environment map and specular
highlights; labels (amodal masks, visible class) and depth come from exact passes over
the same geometry. Importing this package is cheap; GL is imported by :mod:`.gl`.

Entry point: :func:`pourgen.render.sequence.render_record` (one sequence; whole sets of them
are planned and run by :mod:`pourgen.pipeline`).
"""
