"""The headless OpenGL context (EGL), with a one-line error when EGL cannot start."""

from __future__ import annotations

import os

from pourgen.errors import UserError

EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1"
# Name of a libEGL to load instead of the system one (used to test the error path).
LIBEGL_ENV = "POURGEN_LIBEGL"


def create_context(libegl: str | None = None):
    """A standalone moderngl context on EGL (OpenGL 3.3 core or newer).

    ``libegl`` (or the environment variable ``POURGEN_LIBEGL``) names the EGL library to
    load; by default the system's. Any failure to start EGL becomes a
    :class:`~pourgen.errors.UserError` naming the Debian/Ubuntu packages that provide it.
    """
    try:
        import moderngl
    except ImportError:
        raise UserError("rendering needs the Python package moderngl: pip install 'pourgen[render]'") from None
    kwargs = {"standalone": True, "backend": "egl", "require": 330}
    libegl = libegl or os.environ.get(LIBEGL_ENV)
    if libegl:
        kwargs["libegl"] = libegl
    try:
        return moderngl.create_context(**kwargs)
    except Exception as exc:  # glcontext raises bare Exceptions for every EGL failure
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise UserError(
            f"cannot start headless OpenGL (EGL: {reason}): install {EGL_PACKAGES} "
            f"(apt-get install {EGL_PACKAGES})"
        ) from None
