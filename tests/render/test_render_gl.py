"""A machine without a working EGL gets one line naming the packages to install."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pourgen.errors import UserError
from pourgen.render.gl import EGL_PACKAGES, create_context

SNIPPET = (
    "from pourgen.errors import UserError\n"
    "from pourgen.render.gl import create_context\n"
    "try:\n    create_context()\nexcept UserError as e:\n    print(e)\n    raise SystemExit(2)\n"
)


def test_missing_libegl_is_a_one_line_user_error():
    with pytest.raises(UserError) as info:
        create_context(libegl="libEGL_not_installed.so.1")
    message = str(info.value)
    assert "\n" not in message
    for package in EGL_PACKAGES.split():
        assert package in message


@pytest.mark.parametrize("env", [{"POURGEN_LIBEGL": "libEGL_not_installed.so.1"},
                                 {"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/egl_vendor.json"}])
def test_no_egl_driver_in_a_fresh_process(env):
    """No libEGL, or a libEGL without any driver (glvnd finds no vendor): the same error."""
    proc = subprocess.run([sys.executable, "-c", SNIPPET], capture_output=True, text=True,
                          env={**os.environ, **env}, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1 and "cannot start headless OpenGL" in lines[0]
    assert EGL_PACKAGES in lines[0]


def test_context_starts_here():
    ctx = create_context()
    try:
        assert ctx.version_code >= 330
    finally:
        ctx.release()
