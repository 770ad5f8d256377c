"""Rendering backend: chosen explicitly, probed in a child process, recorded as {backend, renderer}."""

from __future__ import annotations

import pytest

from agent import rendering
from agent.errors import ConfigError


def test_probe_renders_with_egl_here_and_reports_the_renderer():
    ok, renderer = rendering.probe("egl")
    assert ok, renderer
    assert renderer and renderer != "unknown"


def test_info_names_backend_renderer_egl_device_and_visible_gpus():
    info = rendering.info()
    assert info["backend"] in rendering.BACKENDS
    assert set(info) == {"backend", "renderer", "egl_device", "cuda_visible_devices"}


def test_unknown_backend_names_the_valid_ones(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "wgl")
    with pytest.raises(ConfigError, match="egl, osmesa, glfw"):
        rendering.configure()


@pytest.mark.parametrize("environ, cuda_index, want", [
    ({}, 1, "1"),  # every GPU visible: the same numbering
    ({"CUDA_VISIBLE_DEVICES": "3"}, 0, "3"),  # a Slurm job given GPU 3: its cuda:0 is EGL device 3
    ({"CUDA_VISIBLE_DEVICES": "2, 5"}, 1, "5"),
    ({"CUDA_VISIBLE_DEVICES": "GPU-8a1f2c3d-0000"}, 0, None),  # a UUID names no EGL number
    ({"CUDA_VISIBLE_DEVICES": "MIG-1234"}, 0, None),
    ({"CUDA_VISIBLE_DEVICES": "0"}, 1, None),  # out of range: let EGL choose, do not guess
    ({"CUDA_VISIBLE_DEVICES": "3", "MUJOCO_EGL_DEVICE_ID": "1"}, 0, "1"),  # the user's choice wins
])
def test_egl_device_follows_cuda_visible_devices(environ, cuda_index, want):
    assert rendering.egl_device_for(cuda_index, environ) == want
