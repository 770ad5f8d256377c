import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


def study_cmd(*args: str) -> list[str]:
    """The `study` command as a subprocess argv, run from this checkout."""
    return [sys.executable, "-m", "study", *args]


@pytest.fixture
def subprocess_env(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["AUGSTUDY_DB"] = f"sqlite:///{tmp_path / 'study.db'}"
    return env
