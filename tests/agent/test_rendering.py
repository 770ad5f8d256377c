"""Rendering backend: chosen explicitly, probed in a child process, recorded as {backend, renderer}."""

from __future__ import annotations

import pytest

from agent import rendering
from agent.errors import ConfigError


def test_probe_renders_with_egl_here_and_reports_the_renderer():
    ok, renderer = rendering.probe("egl")
    assert ok, renderer
    assert renderer and renderer != "unknown"


def test_info_names_backend_renderer_and_egl_device():
    info = rendering.info()
    assert info["backend"] in rendering.BACKENDS
    assert set(info) == {"backend", "renderer", "egl_device"}


def test_unknown_backend_names_the_valid_ones(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "wgl")
    with pytest.raises(ConfigError, match="egl, osmesa, glfw"):
        rendering.configure()
