"""The Python steps of docker/gpu_proof.sh (run from the repository root; see docker/README.md).

    python3 docker/gpu_proof.py prepare DIR                 # here, with network: what the GPU machine lacks
    python3 docker/gpu_proof.py launch DB RUNS --device D [--tiny]   # grids/fidelity.yaml (tiny: TINY on top)
    python3 docker/gpu_proof.py throughput DB RUNS OUT.json --device D --ks 1,2,4,8 --budget S [--tiny]
    python3 docker/gpu_proof.py bench OUT.json --device D --flags exact,bf16 --budget S [--tiny]
    python3 docker/gpu_proof.py summary BENCH.json THROUGHPUT.json

Every size comes from grids/fidelity.yaml; ``TINY`` and ``THROUGHPUT`` are the only overrides, applied with
the grid language's own ``load_grid(path, overrides)`` (validated like the file). Results are written as they
come (JSON rewritten after each step), so a step cut off by its time budget leaves what it measured.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the device machine runs the tree as it is, not an installed package

GRID = ROOT / "grids" / "fidelity.yaml"
TINY = {"seeds": 1, "train_frames": 2000, "eval": {"every_frames": 2000, "episodes": 1},
        "env": {"action_repeat": 10, "image_size": 48},
        "agent": {"seed_frames": 1000, "num_expl_steps": 50, "batch_size": 32}, "launcher": {"runs_per_job": 1}}
"""CI on CPU: the plumbing, not a fidelity test. One seed; action repeat 10 and 48-pixel frames make an
episode of 1000 frames 100 agent steps, so that rendering (15-40 ms a frame here) takes seconds: one episode
of seed frames, then one with 50 updates at batch 32, evaluations of one episode at 0 and at the end."""
THROUGHPUT_FRAMES, TINY_THROUGHPUT_FRAMES = 4000, 2000
"""Frames per run of a throughput pack: one episode of seed frames, then episodes with updates."""
FLAGS = {"exact": [], "bf16": ["--amp", "bf16"], "compile": ["--compile"],
         "compile+cuda_graphs": ["--compile", "--cuda-graphs"],
         "compile+cuda_graphs+bf16": ["--compile", "--cuda-graphs", "--amp", "bf16"]}
"""`study bench agent` speed flags, each timed against the exact path (the plain DrQ-v2 update)."""
# Packages the GPU image lacks (KINDS.md: it has torch, numpy, scipy, pandas, matplotlib, seaborn, statsmodels,
# absl, lxml, protobuf, click, rich, pyyaml, cloudpickle), pinned to what this environment runs.
WHEELS = ("dm-control", "dm-env", "dm-tree", "labmaze", "glfw", "PyOpenGL", "mujoco", "mujoco-core", "submitit",
          "SQLAlchemy", "arch", "pandas")
COPIED = ("rliable",)  # pure Python, not on the package index at the version we run: copied as installed
DM_CONTROL_UNUSED = ("locomotion", "manipulation", "blender", "suite/dog_assets")  # 100 MB of other tasks' assets
PLATFORMS = ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_24_x86_64", "manylinux_2_17_x86_64",
             "manylinux2014_x86_64", "manylinux1_x86_64")
GL_DEBS = ("libvulkan1", "libegl1", "libglvnd0", "libopengl0", "libgl1", "libglx0", "libgles2")
CURVE = ROOT.parent / "shared" / "reference" / "drqv2-curves" / "dmc_cartpole_balance.csv"


def fidelity_grid(tiny: bool, overrides: dict | None = None):
    from study.grid import load_grid

    merged = {**(TINY if tiny else {})}
    for k, v in (overrides or {}).items():
        merged[k] = {**merged.get(k, {}), **v} if isinstance(v, dict) else v
    return load_grid(GRID, merged)


def launch(grid, db: str, runs: str, device: str) -> int:
    from study.launch.launcher import launch as run_launch

    report = run_launch(grid, db, grid.launcher.with_overrides(device=device), run_root=runs, progress=False)
    print(f"{grid.name}: {report.already_done + report.done}/{report.total} runs done"
          + (f", failed: {' '.join(report.failed)}" if report.failed else ""), flush=True)
    return 0 if report.ok else 1


def _write(path: str, data) -> None:
    tmp = Path(path).with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=str) + "\n")
    tmp.replace(path)  # whole files only: a cut-off step never leaves half a JSON


def _pack_figures(db: str, study: str, k: int, frames: int, seed_frames: int, wall: float) -> dict:
    """Frames/s of one pack of k runs: end to end (every frame the runs reached over the wall time, start-up
    included) and steady (the sum over runs of each run's mean episode fps once updates run)."""
    from study.store import Store, reading

    store = Store(db)
    try:
        fps = reading.train_metrics(store, study, ["fps"])
        states = reading.runs(store, study)
    finally:
        store.close()
    reached = fps.groupby("run_id").frame.max() if len(fps) else []
    training = fps[fps.frame > seed_frames]
    steady = training.groupby("run_id").value.mean() if len(training) else []
    return {"k": k, "frames_per_run": frames, "wall_s": round(wall, 2), "runs_done": int((states.status == "done").sum()),
            "frames_reached": int(sum(reached)), "end_to_end_frames_per_s": round(float(sum(reached)) / wall, 1),
            "steady_train_frames_per_s": round(float(sum(steady)), 1), "runs_measured_steady": len(steady)}


def throughput(db: str, runs: str, out: str, device: str, ks: list[int], budget: float, tiny: bool) -> int:
    """One pack of k short runs per k on the one device, each within its share of ``budget`` seconds."""
    frames = TINY_THROUGHPUT_FRAMES if tiny else THROUGHPUT_FRAMES
    results, deadline = {"device": device, "packs": []}, time.monotonic() + budget
    for i, k in enumerate(ks):
        share = (deadline - time.monotonic()) / (len(ks) - i)
        if share < 5:
            results["packs"].append({"k": k, "skipped": "out of time"})
            continue
        study = f"throughput-k{k}"
        over = {"study": study, "seeds": k, "train_frames": frames, "eval": {"every_frames": frames, "episodes": 1},
                "agent": {"seed_frames": 1000, "num_expl_steps": 500}, "launcher": {"runs_per_job": k}}
        fidelity_grid(tiny, over)  # validated here: a bad override fails before any time is spent
        cmd = [sys.executable, __file__, "launch", db, runs, "--device", device, "--overrides", json.dumps(over)] + (["--tiny"] if tiny else [])
        t0 = time.monotonic()
        try:
            code = subprocess.run(cmd, timeout=share).returncode
        except subprocess.TimeoutExpired:
            code = "timed out"
        row = _pack_figures(db, study, k, frames, 1000, time.monotonic() - t0)
        row["exit"] = code
        results["packs"].append(row)
        _write(out, results)
        print(f"throughput k={k}: {row}", flush=True)
    _write(out, results)
    return 0 if all(p.get("exit") == 0 for p in results["packs"]) else 1


def bench(out: str, device: str, names: list[str], budget: float, tiny: bool) -> int:
    """`study bench agent --json` for each speed flag set of ``names``, within ``budget`` seconds in all, added
    to what ``out`` already holds (the exact path is timed first, by an earlier call)."""
    unknown = [n for n in names if n not in FLAGS]
    if unknown:
        raise ValueError(f"unknown flag set {unknown[0]!r}; valid: {', '.join(FLAGS)}")
    results: dict = json.loads(Path(out).read_text()) if Path(out).exists() else {}
    deadline, status = time.monotonic() + budget, 0
    for name in names:
        left = deadline - time.monotonic()
        if left < 10:
            results[name] = {"skipped": "out of time"}
            continue
        cmd = [sys.executable, "-m", "study", "bench", "agent", "--device", device, "--json", *FLAGS[name]]
        cmd += ["--tiny", "--threads", "1"] if tiny else []
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=left)
            results[name] = json.loads(done.stdout) if done.returncode == 0 else {"error": done.stderr[-2000:]}
            status |= done.returncode != 0
        except subprocess.TimeoutExpired:
            results[name], status = {"skipped": f"cut off at its time budget ({left:.0f} s)"}, 1
        except json.JSONDecodeError:
            results[name], status = {"error": "no JSON on stdout"}, 1
        exact = results.get("exact", {})
        for r in results.values():  # each flag set against our exact path, measured on the same machine
            if "update_s_ours" in r and "update_s_ours" in exact:
                r["update_speedup_vs_exact"] = exact["update_s_ours"] / r["update_s_ours"]
        _write(out, results)
        print(f"bench {name}: update {results[name].get('update_s_ours', '-')} s, loss gap vs plain "
              f"{results[name].get('max_relative_loss_gap', '-')}", flush=True)
    return status


GOAL_FRAMES_PER_S = 1000
"""The goal: frames/s of training on one GPU, the packed runs together."""


def summary(bench_json: str, throughput_json: str) -> int:
    """The figures of the GPU proof, one line each, from the files the other steps wrote."""
    def read(path):
        return json.loads(Path(path).read_text()) if Path(path).exists() else {}

    for name, r in read(bench_json).items():
        if "update_s_ours" not in r:
            print(f"bench {name}: {r.get('skipped') or 'failed'}")
            continue
        print(f"bench {name}: update {r['update_s_ours'] * 1e3:.2f} ms at batch {r['batch']} "
              f"(x{r.get('update_speedup_vs_exact', 1):.2f} vs exact), frames/s end to end "
              f"{r['end_to_end_frames_per_s_ours']:.1f}, max relative loss gap vs plain {r['max_relative_loss_gap']:.2g}")
    for p in read(throughput_json).get("packs", []):
        if "skipped" in p:
            print(f"throughput k={p['k']}: {p['skipped']}")
            continue
        goal = "meets" if p["steady_train_frames_per_s"] >= GOAL_FRAMES_PER_S else "below"
        print(f"throughput k={p['k']}: {p['steady_train_frames_per_s']:.0f} training frames/s together "
              f"({goal} the {GOAL_FRAMES_PER_S:,} goal), {p['end_to_end_frames_per_s']:.0f} end to end with "
              f"start-up, {p['runs_done']}/{p['k']} runs done in {p['wall_s']:.0f} s (exit {p['exit']})")
    return 0


def prepare(target: str) -> int:
    """Into ``target``: wheels (Python 3.12, x86-64) of what the GPU image lacks, dm_control and rliable as
    importable folders, the GL/EGL loaders' .deb files, and DrQ-v2's published cartpole_balance curve."""
    target_dir = Path(target)
    wheels, site = target_dir / "wheels", target_dir / "site"
    for d in (wheels, site):
        shutil.rmtree(d, ignore_errors=True)
        d.mkdir(parents=True)
    pins = [f"{name}=={metadata.version(name)}" for name in WHEELS]
    pip = [sys.executable, "-m", "pip", "download", "-q", "--no-deps", "--only-binary=:all:", "--python-version",
           "3.12", "--implementation", "cp", *[a for p in PLATFORMS for a in ("--platform", p)], "-d", str(wheels)]
    subprocess.run(pip + pins, check=True)
    dm = next(wheels.glob("dm_control-*.whl"))  # unpacked without other tasks' assets: 56 MB -> 10 MB
    shutil.unpack_archive(dm, site, "zip")
    dm.unlink()
    for unused in DM_CONTROL_UNUSED:
        shutil.rmtree(site / "dm_control" / unused, ignore_errors=True)
    for name in COPIED:
        module = __import__(name)
        shutil.copytree(Path(module.__file__).parent, site / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(CURVE, target_dir / CURVE.name)
    gl = target_dir / "gl"
    gl.mkdir(exist_ok=True)
    apt = ["-oAPT::Architecture=amd64", "-oAPT::Architectures=amd64", "-oDir::State::Lists=/tmp/amd64"]
    os.makedirs("/tmp/amd64/partial", exist_ok=True)
    if subprocess.run(["apt-get", *apt, "-qq", "update"]).returncode == 0:
        subprocess.run(["apt-get", *apt, "-qq", "download", *GL_DEBS], cwd=gl)
    size = sum(f.stat().st_size for f in target_dir.rglob("*") if f.is_file())
    print(f"{target}: {size / 2**20:.1f} MiB (the working tree that travels must stay under 64 MiB)")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="step", required=True)
    s = sub.add_parser("prepare")
    s.add_argument("target")
    for name in ("launch", "throughput"):
        s = sub.add_parser(name)
        s.add_argument("db")
        s.add_argument("runs")
        if name == "throughput":
            s.add_argument("out")
            s.add_argument("--ks", default="1,2,4,8")
            s.add_argument("--budget", type=float, required=True)
        s.add_argument("--device", required=True)
        s.add_argument("--tiny", action="store_true")
        s.add_argument("--overrides", default="{}", help=argparse.SUPPRESS)
    s = sub.add_parser("bench")
    s.add_argument("out")
    s.add_argument("--device", required=True)
    s.add_argument("--flags", required=True, help=f"comma-separated flag sets: {', '.join(FLAGS)}")
    s.add_argument("--budget", type=float, required=True)
    s.add_argument("--tiny", action="store_true")
    s = sub.add_parser("summary")
    s.add_argument("bench")
    s.add_argument("throughput")
    a = p.parse_args(argv)
    from study.errors import AugstudyError

    try:
        if a.step == "prepare":
            return prepare(a.target)
        if a.step == "bench":
            return bench(a.out, a.device, a.flags.split(","), a.budget, a.tiny)
        if a.step == "summary":
            return summary(a.bench, a.throughput)
        if a.step == "throughput":
            ks = [int(k) for k in a.ks.split(",")]
            return throughput(a.db, a.runs, a.out, a.device, ks, a.budget, a.tiny)
        return launch(fidelity_grid(a.tiny, json.loads(a.overrides)), a.db, a.runs, a.device)
    except (AugstudyError, subprocess.CalledProcessError, ValueError) as e:
        print(f"gpu_proof {a.step}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # the phase's time budget (timeout's SIGTERM, turned into this by the launcher)
        print(f"gpu_proof {a.step}: stopped at its time budget; launched again, runs resume from their "
              "checkpoints", file=sys.stderr)
        return 124


if __name__ == "__main__":
    sys.exit(main())
