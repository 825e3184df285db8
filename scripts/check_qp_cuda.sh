#!/usr/bin/env bash
# On a GPU machine: build the CUDA kernel of the posture QP (vfi_jax.qp.backends.cuda), check it against
# the XLA path and the reference optima, time its build settings, run its tests, and benchmark
# the fastest setting next to the XLA path.
#   bash scripts/check_qp_cuda.sh OUT_DIR
# Writes OUT_DIR/{qp_cuda_check.json, check.log, pytest.log, qp_gpu_cuda_h100.json, bench.log,
# ptxas_qp_ipm.txt}.
set -o pipefail
OUT=${1:?usage: check_qp_cuda.sh OUT_DIR}
mkdir -p "$OUT"
export PYTHONPATH=. PYTHONUNBUFFERED=1 VFI_JAX_CACHE=${VFI_JAX_CACHE:-/tmp/vfi_jax_cache}
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
nvcc --version | tail -2
python3 -c "import jax; print('jax', jax.__version__, jax.devices())"
timeout 240 python3 scripts/check_qp_cuda.py --sizes 8192 65536 --warps 1 2 --maxrreg 200 168 128 \
  --out "$OUT/qp_cuda_check.json" 2>&1 | tee "$OUT/check.log"
cat "$VFI_JAX_CACHE"/qp_cuda/*.ptxas.txt > "$OUT/ptxas_qp_ipm.txt" 2>/dev/null
best=$(python3 -c "
import json; rows = [r for r in json.load(open('$OUT/qp_cuda_check.json'))['timing'] if r['B'] == 65536]
b = max(rows, key=lambda r: r['qps']); print(b['warps'], b['maxrreg'])" 2>/dev/null || echo "1 0")
set -- $best
echo "fastest at 65536: warps $1, maxrregcount $2"
timeout 300 python3 -m pytest tests/test_qp_cuda.py -q -rs -p no:cacheprovider 2>&1 | tee "$OUT/pytest.log"
timeout 200 python3 scripts/bench_qp.py --only ours --backend ipm cuda --sizes 8192 65536 --dtypes float64 \
  --chunk none --no-warm --reps 3 --ref-file tests/data/qp_reference.json --cuda-warps "$1" --cuda-maxrreg "$2" \
  --out "$OUT/qp_gpu_cuda_h100.json" 2>&1 | tee "$OUT/bench.log"
