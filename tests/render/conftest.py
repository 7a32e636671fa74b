"""Fixtures of the render tests: one GL context for the session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def renderer():
    from pourgen.render.renderer import Renderer

    r = Renderer(160, 120)
    yield r
    r.release()
