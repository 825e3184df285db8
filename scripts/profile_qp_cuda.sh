#!/usr/bin/env bash
# On a GPU machine: time the posture QP's CUDA kernel outside JAX (the stand-alone driver,
# scripts/qp_cuda_driver.cu), compare other versions of its source, and profile it with Nsight
# Compute (which crashes inside the JAX process).
#   bash scripts/profile_qp_cuda.sh OUT_DIR [OTHER_VERSION.cu ...]
# Writes OUT_DIR/{timing.jsonl, profile.log, qp_ipm.sass, ncu_details.txt, ncu_source.csv}: one
# JSON line per version (this tree's first; QP/s of the kernel alone at B = 65,536, agreement
# with the XLA path), the SASS of this tree's build, and ncu's details and per-instruction
# source page of one launch of it.
set -o pipefail
OUT=${1:?usage: profile_qp_cuda.sh OUT_DIR [OTHER_VERSION.cu ...]}
shift
mkdir -p "$OUT"
export PYTHONPATH=. PYTHONUNBUFFERED=1
DATA=${QP_ARGS_DIR:-/tmp/qp_args}
BIN=${QP_DRIVER_DIR:-/tmp/qp_driver}
mkdir -p "$BIN"
{
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
nvcc --version | tail -1
ncu --version | tail -1
python3 scripts/profile_qp_cuda.py dump "$DATA" --size 65536 &
python3 scripts/profile_qp_cuda.py build "$BIN/v0" &
i=1
for src in "$@"; do
  python3 scripts/profile_qp_cuda.py build "$BIN/v$i" --source "$src" &
  i=$((i + 1))
done
wait
for exe in "$BIN"/v*; do
  python3 scripts/profile_qp_cuda.py run "$exe" "$DATA" --reps 10 --check | tee -a "$OUT/timing.jsonl"
done
cuobjdump -sass "$BIN/v0" > "$OUT/qp_ipm.sass"
ncu --clock-control none --set full --import-source yes -k regex:qp_ipm -c 1 -f -o "$BIN/qp_ipm" \
  "$BIN/v0" "$DATA" 2 0
ncu -i "$BIN/qp_ipm.ncu-rep" --page details > "$OUT/ncu_details.txt"
ncu -i "$BIN/qp_ipm.ncu-rep" --page source --csv --print-source sass > "$OUT/ncu_source.csv"
} 2>&1 | tee "$OUT/profile.log"
