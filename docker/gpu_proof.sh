#!/usr/bin/env bash
# The GPU proof: on a bare GPU machine, in one call of at most 10 minutes, does our agent learn as DrQ-v2
# does (grids/fidelity.yaml against the published curve) and how fast does one GPU train? See docker/README.md.
#   bash docker/gpu_proof.sh --prepare   # here, with network: .proof/ (wheels, GL loaders, the DrQ-v2 curve)
#   bash docker/gpu_proof.sh             # on the GPU machine, .proof carried; results in $OUT
#   bash docker/gpu_proof.sh --tiny      # CPU, tiny sizes (CI): every phase end to end (462 s measured on 2 cores at load 5)
# Phases, each with a hard time budget (seconds on the GPU; the whole run ends within DEADLINE_S=540):
#   setup 45 (install .proof, GL) | check 40 (nvidia-smi, study doctor: EGL on the GPU) | fidelity 270 |
#   report 30 | bench exact 45 | throughput k=1,2,4,8 100 | bench speed flags: what is left.
# What it writes to $OUT (8 files at most come back): gpu_proof.log, env.txt, fidelity.db, report.tar.gz,
# bench_agent.json, throughput.json, summary.txt. Each phase writes as it ends: a cut-off run keeps the rest.
set -uo pipefail
cd "$(dirname "$0")/.."
tiny=0
case "${1:-}" in
  --prepare) exec python3 docker/gpu_proof.py prepare .proof ;;
  --tiny) tiny=1 ;;
  "") ;;
  *) echo "usage: bash docker/gpu_proof.sh [--tiny | --prepare]" >&2; exit 2 ;;
esac
out="${OUT:-$(mktemp -d)}"
mkdir -p "$out"
work="$(mktemp -d)"
exec > >(tee -a "$out/gpu_proof.log") 2>&1
start=$SECONDS
failed=()
export PYTHONUNBUFFERED=1 MUJOCO_GL=egl PYOPENGL_PLATFORM=egl PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
if [ "$tiny" = 1 ]; then
  # CI: one run per phase (each run evaluates 2 episodes of 500 steps), the exact path only (compiling takes
  # a minute on CPU; bf16 and compile are tested in tests/agent/test_drqv2.py)
  # 2 shared CPU cores run a tiny run in 40 s idle, 3-4x slower under load: budgets that only stop a hang
  device=cpu tiny_flag=--tiny fidelity_s=300 bench_s=120 through_s=240 ks=1 exact=exact flags=
  deadline="${DEADLINE_S:-840}"
else
  device=cuda tiny_flag= fidelity_s=270 bench_s=45 through_s=100 ks=1,2,4,8 exact=exact
  deadline="${DEADLINE_S:-540}"
  flags=bf16,compile,compile+cuda_graphs,compile+cuda_graphs+bf16
fi
budget() {  # budget SECONDS: the phase's own budget, never past the deadline (10 s kept for the summary)
  local left=$((deadline - (SECONDS - start) - 10))
  echo $(($1 < left ? $1 : (left > 1 ? left : 1)))
}
phase() {  # phase NAME SECONDS COMMAND...: run under its budget, log its time and outcome
  local name=$1 secs; secs=$(budget "$2"); shift 2
  echo "== $name (budget ${secs} s, at $((SECONDS - start)) s)"
  local t0=$SECONDS rc=0
  # timeout signals its whole process group: a cut-off phase leaves no packed run behind on the GPU
  timeout --kill-after=10 "$secs" bash -c '"$@"' _ "$@" || rc=$?
  echo "== $name: exit $rc after $((SECONDS - t0)) s"
  [ "$rc" = 0 ] || failed+=("$name (exit $rc)")
}
db="sqlite:///$work/fidelity.db"

setup() {
  [ -d .proof ] || { echo "no .proof/ (run --prepare here first): using what the machine has"; return 0; }
  if [ -d .proof/gl ] && ls .proof/gl/*.deb >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    for f in .proof/gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
  fi
  if ls .proof/wheels/*.whl >/dev/null 2>&1; then
    # pandas only where the image's is 3.x or missing: arch (rliable) needs pandas < 3
    local skip; skip=$(python3 -c "import pandas; print('pandas' if int(pandas.__version__.split('.')[0]) < 3 else '')" 2>/dev/null)
    local wheels=(); for w in .proof/wheels/*.whl; do [[ -n "$skip" && $(basename "$w") == pandas-* ]] || wheels+=("$w"); done
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site "${wheels[@]}" || return 1
  fi
  echo "export PYTHONPATH=/tmp/site:$PWD/.proof/site:$PYTHONPATH" > "$work/env.sh"
}
check() {
  { date -u; uname -a; nvidia-smi 2>&1 || echo "no nvidia-smi"; python3 -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available())"
    python3 -m study doctor --db "$db" --run-root "$work/runs" --device "$device" --min-free-gb 1; } 2>&1 | tee "$out/env.txt"
  return "${PIPESTATUS[0]}"
}
fidelity() {
  local curve=.proof/dmc_cartpole_balance.csv
  [ -f "$curve" ] || curve=../shared/reference/drqv2-curves/dmc_cartpole_balance.csv
  python3 -m study import drqv2-curves "$curve" --db "$db" || return 1
  python3 docker/gpu_proof.py launch "$db" "$work/runs" --device "$device" $tiny_flag
}
report() {
  python3 -m study report study fidelity --db "$db" --out "$work/report" --reps 1000 | tee "$work/report.txt"
  local rc=${PIPESTATUS[0]}
  cp "$work/report.txt" "$work/report/"
  tar -czf "$out/report.tar.gz" -C "$work" report
  python3 -c "import sqlite3,sys; sqlite3.connect(sys.argv[1]).backup(sqlite3.connect(sys.argv[2]))" \
    "$work/fidelity.db" "$out/fidelity.db"  # a consistent copy, whatever the WAL holds
  return "$rc"
}

export -f setup check fidelity report
export out work db device tiny_flag
phase setup 45 setup
[ -f "$work/env.sh" ] && . "$work/env.sh"
phase check 40 check
phase fidelity "$fidelity_s" fidelity
phase report 30 report
bench_json="$out/bench_agent.json"
phase "bench exact" "$bench_s" python3 docker/gpu_proof.py bench "$bench_json" --device "$device" --flags "$exact" \
  --budget "$(($(budget "$bench_s") - 3))" $tiny_flag
phase throughput "$through_s" python3 docker/gpu_proof.py throughput "sqlite:///$work/throughput.db" "$work/truns" \
  "$out/throughput.json" --device "$device" --ks "$ks" --budget "$(($(budget "$through_s") - 5))" $tiny_flag
if [ -n "$flags" ]; then  # the speed flags compile: whatever time is left, after everything else has its figures
  phase "bench flags" 600 python3 docker/gpu_proof.py bench "$bench_json" --device "$device" --flags "$flags" \
    --budget "$(($(budget 600) - 5))"
fi
{
  echo "gpu proof ($([ "$tiny" = 1 ] && echo tiny, CPU || echo "device $device")): $((SECONDS - start)) s"
  grep -h "fidelity verdict" "$work/report.txt" 2>/dev/null || echo "fidelity verdict: no report"
  python3 docker/gpu_proof.py summary "$bench_json" "$out/throughput.json" 2>&1
  if [ ${#failed[@]} -eq 0 ]; then echo "all phases passed"; else printf 'failed: %s\n' "${failed[@]}"; fi
} | tee "$out/summary.txt"
[ ${#failed[@]} -eq 0 ]
