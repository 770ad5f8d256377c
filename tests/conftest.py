import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
# One torch/OpenMP thread per test process and per process a test starts (they inherit this environment, and
# the launcher caps each run's threads at it): with two OpenMP threads per process on two shared cores every
# barrier waits a scheduler slice (the tiny training test: 199 s at load 6, 28 s with one thread).
os.environ["OMP_NUM_THREADS"] = "1"
ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Each test starts on one intra-op thread, whatever an earlier one (an in-process run) set."""
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


@pytest.fixture
def two_torch_threads():
    """Two intra-op threads for one test (work split over threads, e.g. the augmentation block pool)."""
    import torch

    torch.set_num_threads(2)
    yield
    torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _native_kernels_back_on():
    """A test that switches the compiled augmentation kernels off (in-process runs do, from their
    SpeedConfig) must not leave them off for the next one."""
    yield
    if "agent.augment.native" in sys.modules:
        sys.modules["agent.augment.native"].set_enabled(True)


def study_cmd(*args: str) -> list[str]:
    """The `study` command as a subprocess argv, run from this checkout."""
    return [sys.executable, "-m", "study", *args]


@pytest.fixture
def subprocess_env(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["AUGSTUDY_DB"] = f"sqlite:///{tmp_path / 'study.db'}"
    return env


def study_main(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    """``study ARGS`` as a user runs it (``study.cli.main``): exit code and everything printed."""
    from study import cli

    monkeypatch.setattr(sys, "argv", ["study", *args])
    code = 0
    try:
        cli.main()
    except SystemExit as e:
        code = e.code or 0
    out = capsys.readouterr()
    return code, out.out + out.err


def one_line_error(code: int, output: str, *fragments: str) -> str:
    """The one ``error: ...`` line a refused command prints (exit code 2, no traceback), holding ``fragments``."""
    assert code == 2 and "Traceback" not in output, output
    lines = [line for line in output.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, output
    for fragment in fragments:
        assert fragment in lines[0], (fragment, output)
    return lines[0]


# The files whose tests take minutes (measured with --durations: the micro grid end to end 300-480 s, the GPU
# proof on CPU 90 s, the Slurm cluster's 5 minutes) run first: with `-n 2 --dist loadfile` a file runs on one
# worker, and the longest started last would leave the other worker idle at the end (longest first balances).
# xdist would reorder files by their number of tests (the one-test micro file last): it keeps this order instead.
LONGEST_FIRST = ("tests/test_e2e_micro.py", "tests/study/launch/test_slurm.py", "tests/test_gpu_proof.py",
                 "tests/study/launch/test_launcher.py", "tests/study/launch/test_claims.py",
                 "tests/study/launch/test_status.py", "tests/study/launch/test_sharing.py",
                 "tests/study/launch/test_adaptive.py", "tests/agent/test_train.py",
                 "tests/study/reports/test_report_bench.py", "tests/study/test_rehearsal.py")


def pytest_configure(config):
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items):
    def rank(item) -> int:
        path = Path(str(item.fspath)).relative_to(ROOT).as_posix()
        return LONGEST_FIRST.index(path) if path in LONGEST_FIRST else len(LONGEST_FIRST)

    items.sort(key=rank)  # stable: every other file keeps its order
