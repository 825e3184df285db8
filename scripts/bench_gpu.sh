#!/usr/bin/env bash
# The GPU benchmarks of the docs, each under a time limit, their JSON and logs in one folder:
#
#   scripts/bench_gpu.sh OUT_DIR [PART ...]       # parts: linalg qp posture plan replay (default: all)
#   LIMIT=300 scripts/bench_gpu.sh out/gpu qp     # seconds per part (default 240)
#
# linalg  scripts/bench_qp_linalg.py, each operation of an IPM iteration alone, B = 8,192 and
#         65,536, every vfi_jax.qp.cholesky method (docs/qp.md, "Where an iteration's time goes")
# qp      scripts/bench_qp.py, our solver only (XLA path and fused kernel), B up to 65,536, float64 and float32, one vmap,
#         with and without the compaction of unfinished lanes (--compact)
#         (docs/qp.md; accuracy against the stored reference optima, no CPU solvers needed)
# posture scripts/bench_posture.py, batches of 8 / 256 / 2,048 posture calls, with and
#         without compaction (docs/posture.md)
# plan    scripts/plan_all.py, flat_ground seed 0 at horizons 1 and 2, 64 calls per batch
#         (benchmarks/RESULTS.md and CHANGELOG.md)
# replay  scripts/bench_replay.py, MuJoCo C vs mujoco-mjx at 1 / 256 / 4,096 replays
#         (docs/validation.md)
#
# Runs from the source tree (PYTHONPATH=. is set); a part that fails or runs out of time is
# reported and the next one still runs. Exit status: the number of parts that failed.
set -u -o pipefail
out=${1:?usage: scripts/bench_gpu.sh OUT_DIR [qp|posture|plan|replay ...]}
shift
parts=("$@")
[ ${#parts[@]} -eq 0 ] && parts=(linalg qp posture plan replay)
limit=${LIMIT:-240}
py=${PYTHON:-python3}
cd "$(dirname "$0")/.." || exit 1
for part in "${parts[@]}"; do
    case $part in linalg|qp|posture|plan|replay) ;; *) echo "unknown part '$part' (expected linalg, qp, posture, plan or replay)" >&2; exit 2 ;; esac
done
export PYTHONPATH=".${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
mkdir -p "$out"
failed=0
for part in "${parts[@]}"; do
    case $part in
        linalg) cmd=(scripts/bench_qp_linalg.py --sizes 8192 65536 --out "$out/qp_linalg_gpu.json") ;;
        qp) cmd=(scripts/bench_qp.py --gpu --only ours --backend ipm pallas --sizes 1 1024 8192 65536 --dtypes float64 float32
                 --compact on off --no-warm --chunk none --ref-file tests/data/qp_reference.json
                 --out "$out/qp_gpu.json") ;;
        posture) cmd=(scripts/bench_posture.py --sizes 8 256 2048 --repeats 2 --compact on off
                      --out "$out/posture_gpu.json") ;;
        plan) cmd=(scripts/plan_all.py --scenarios flat_ground --seeds 0 --horizons 1 2 --batch-size 64
                   --out "$out/plan_all_gpu.json") ;;
        replay) cmd=(scripts/bench_replay.py --sizes 1 256 4096 --out "$out/replay_gpu.json") ;;
    esac
    echo "== $part: ${cmd[*]}"
    timeout "$limit" "$py" "${cmd[@]}" 2>&1 | tee "$out/$part.log"
    rc=${PIPESTATUS[0]}
    echo "== $part: exit $rc$([ "$rc" -eq 124 ] && echo " (stopped after $limit s)")"
    [ "$rc" -ne 0 ] && failed=$((failed + 1))
done
exit $failed
