"""docker/ stays in step with pyproject.toml: the image installs what the project declares, no more, no less.

Docker cannot run here, so the files are parsed: the torch pin satisfies the declared range and is
the same in both recipes, the project is installed from pyproject (not a second dependency list),
every package directory is copied in, the base image's Python satisfies requires-python, and the
GL/EGL pieces MuJoCo needs are there.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import tomllib
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.version import Version

ROOT = Path(__file__).resolve().parent.parent
DOCKERFILE = (ROOT / "docker" / "Dockerfile").read_text()
APPTAINER = (ROOT / "docker" / "augstudy.def").read_text()
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
GL_PACKAGES = {"libegl1", "libgl1", "libglvnd0", "libopengl0"}
# Python of each Ubuntu release the recipes may start from.
UBUNTU_PYTHON = {"22.04": "3.10", "24.04": "3.12"}


def declared(name: str) -> SpecifierSet:
    for dep in PYPROJECT["project"]["dependencies"]:
        req = Requirement(dep)
        if req.name == name:
            return req.specifier
    raise AssertionError(f"{name} not declared in pyproject.toml")


def torch_pins() -> list[str]:
    return re.findall(r"TORCH_VERSION=([0-9][^\s\"]*)", DOCKERFILE) + \
        re.findall(r"TORCH_VERSION=([0-9][^\s\"]*)", APPTAINER)


def test_torch_pin_is_one_version_that_pyproject_allows():
    pins = torch_pins()
    assert len(pins) == 2 and len(set(pins)) == 1, pins
    assert Version(pins[0]) in declared("torch")
    index = re.findall(r"TORCH_INDEX_URL=(\S+)", DOCKERFILE) + re.findall(r"TORCH_INDEX_URL=(\S+)", APPTAINER)
    assert len(set(index)) == 1 and "/whl/cu" in index[0]


def test_project_is_installed_from_pyproject_and_nothing_else_is_pip_installed():
    for text, install in ((DOCKERFILE, "pip install --no-cache-dir ."), (APPTAINER, "pip install --no-cache-dir /opt/augstudy")):
        assert install in text
        pip_lines = [line for line in text.splitlines() if "pip install" in line]
        extra = [line for line in pip_lines if "torch==" not in line and install not in line]
        assert not extra, f"dependencies installed outside pyproject.toml: {extra}"
        assert "requirements" not in text


def test_every_package_and_file_the_install_needs_is_copied():
    packages = {p.rstrip("*") for p in PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"]}
    needed = packages | {"pyproject.toml", PYPROJECT["project"]["readme"], "grids", "docker/smoke.sh"}
    docker_copied = {src for line in re.findall(r"^COPY\s+(.+)$", DOCKERFILE, re.M) for src in line.split()[:-1]}
    apptainer_copied = set(re.findall(r"^\s+(\S+)\s+/opt/augstudy/", APPTAINER.split("%files")[1].split("%")[0], re.M))
    assert needed <= docker_copied, needed - docker_copied
    assert needed <= apptainer_copied, needed - apptainer_copied
    for path in needed - {PYPROJECT["project"]["readme"]}:
        assert (ROOT / path).exists(), path


def test_readme_that_pyproject_names_exists():
    # `pip install .` (both images, and any user install) fails if pyproject's readme is missing.
    assert (ROOT / PYPROJECT["project"]["readme"]).exists(), "pyproject.toml names a readme that is not there"


def test_base_image_python_satisfies_requires_python():
    requires = SpecifierSet(PYPROJECT["project"]["requires-python"])
    bases = re.findall(r"nvidia/cuda:\S+-ubuntu(\d\d\.\d\d)", DOCKERFILE.split("FROM")[0] + APPTAINER)
    assert bases and len(set(bases)) == 1, bases
    assert Version(UBUNTU_PYTHON[bases[0]]) in requires


def test_gl_libraries_graphics_capability_and_egl_are_in_both():
    for text in (DOCKERFILE, APPTAINER):
        assert set(text.split()) >= GL_PACKAGES
        assert re.search(r"NVIDIA_DRIVER_CAPABILITIES=\S*graphics", text)
        assert "MUJOCO_GL=egl" in text
        assert "libEGL_nvidia.so.0" in text
    assert 'ENTRYPOINT ["study"]' in DOCKERFILE
    assert 'exec study "$@"' in APPTAINER


def test_smoke_script_parses_and_runs_doctor_then_the_micro_grid():
    smoke = ROOT / "docker" / "smoke.sh"
    assert subprocess.run(["bash", "-n", str(smoke)]).returncode == 0
    text = smoke.read_text()
    assert text.index("study doctor") < text.index("study launch") and "micro.yaml" in text
    assert (ROOT / "grids" / "micro.yaml").exists()
