"""docker/gpu_proof.sh: the GPU proof, run end to end on CPU at tiny sizes (--tiny), for real: dm_control
renders through EGL, runs train into SQLite, `study report` gives the fidelity verdict, `study bench agent`
and a packed launch give the throughput figures. What comes back from a device call is bounded (8 files):
the test holds the script to it."""

from __future__ import annotations

import json
import os
import re
import sqlite3
import subprocess
import time

import pytest

from tests.conftest import ROOT

SCRIPT = ROOT / "docker" / "gpu_proof.sh"
OUTPUTS = {"gpu_proof.log", "env.txt", "fidelity.db", "report.tar.gz", "bench_agent.json", "throughput.json",
           "summary.txt"}


def test_script_parses_and_its_phases_fit_one_device_call():
    assert subprocess.run(["bash", "-n", str(SCRIPT)]).returncode == 0
    text = SCRIPT.read_text()
    gpu = re.search(r"device=cuda tiny_flag= fidelity_s=(\d+) bench_s=(\d+) through_s=(\d+).*\n"
                    r'  deadline="\$\{DEADLINE_S:-(\d+)\}"', text)
    *budgets, deadline = gpu.groups()
    assert deadline == "540"  # 9 of a device call's 10 minutes
    fixed = 45 + 40 + 30  # setup, check, report
    assert fixed + sum(map(int, budgets)) <= 540
    assert len(OUTPUTS) <= 8 and all(name in text for name in OUTPUTS - {"gpu_proof.log"})


def test_unknown_option_is_one_line_of_usage():
    out = subprocess.run(["bash", str(SCRIPT), "--fast"], capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.strip() == "usage: bash docker/gpu_proof.sh [--tiny | --prepare]"


@pytest.mark.slow
def test_tiny_proof_end_to_end_on_cpu(tmp_path):
    env = {**os.environ, "OUT": str(tmp_path / "out"), "MUJOCO_GL": "egl"}
    t0 = time.monotonic()
    done = subprocess.run(["bash", str(SCRIPT), "--tiny"], env=env, capture_output=True, text=True, timeout=900)
    took = time.monotonic() - t0
    out = tmp_path / "out"
    log = (out / "gpu_proof.log").read_text() if (out / "gpu_proof.log").exists() else done.stdout
    assert done.returncode == 0, log[-6000:] + done.stderr[-2000:]
    assert {p.name for p in out.iterdir()} == OUTPUTS
    summary = (out / "summary.txt").read_text()
    assert "all phases passed" in summary, summary
    assert "fidelity verdict (cartpole_balance, 1 counted runs): tiny run: not a fidelity test" in summary
    con = sqlite3.connect(out / "fidelity.db")
    assert con.execute("SELECT r.status, r.device FROM runs r JOIN studies s ON s.id = r.study_id "
                       "WHERE s.name = 'fidelity'").fetchall() == [("done", "cpu")]
    # evaluated at 0 and at its budget
    assert con.execute("SELECT DISTINCT e.frame FROM eval_episodes e JOIN runs r ON r.id = e.run_id JOIN studies s "
                       "ON s.id = r.study_id WHERE s.name = 'fidelity' ORDER BY e.frame").fetchall() == [(0,), (2000,)]
    con.close()
    bench = json.loads((out / "bench_agent.json").read_text())
    assert bench["exact"]["update_s_ours"] > 0 and bench["exact"]["max_relative_loss_gap"] < 1e-2
    pack = json.loads((out / "throughput.json").read_text())["packs"][0]
    assert (pack["k"], pack["runs_done"], pack["exit"]) == (1, 1, 0) and pack["end_to_end_frames_per_s"] > 0
    subprocess.run(["tar", "-xzf", str(out / "report.tar.gz"), "-C", str(tmp_path)], check=True)
    assert {"fidelity.png", "fidelity.csv", "fidelity.md", "learning_curves.png"} <= \
        {p.name for p in (tmp_path / "report").iterdir()}
    print(f"tiny GPU proof on CPU: {took:.0f} s")
