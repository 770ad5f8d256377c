#!/usr/bin/env bash
# Inside the image: `study doctor`, then the micro-grid end to end, into a throw-away database.
#   docker run --rm --gpus all --entrypoint /opt/augstudy/docker/smoke.sh augstudy
#   apptainer exec --nv augstudy.sif /opt/augstudy/docker/smoke.sh
# DEVICE=cpu runs it without a GPU. Exits non-zero on the first failing step.
set -euo pipefail
device="${DEVICE:-cuda}"
grid="${GRID:-/opt/augstudy/grids/micro.yaml}"
work="$(mktemp -d)"
db="sqlite:///${work}/smoke.db"
echo "== study doctor (device ${device})"
study doctor --db "${db}" --run-root "${work}/runs" --device "${device}" --min-free-gb 1
echo "== micro-grid: ${grid}"
study launch "${grid}" --db "${db}" --run-root "${work}/runs" --executor local --device "${device}" --no-progress
study status --db "${db}"
echo "== smoke passed (results in ${work})"
