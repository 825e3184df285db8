"""The posture QP's CUDA kernel outside JAX: dump its arguments, build the stand-alone driver, time it.

    python scripts/profile_qp_cuda.py dump DIR --size 65536       # the benchmark's problems
    python scripts/profile_qp_cuda.py build EXE [--source OTHER.cu] [--maxrreg R] [-D NAME=VALUE ...]
    python scripts/profile_qp_cuda.py run EXE DIR --warps 2 --reps 5 [--check]

``dump`` writes the arguments ``vfi_jax.qp.backends.cuda.solve`` passes the kernel for the first
``--size`` problems of ``scripts/bench_qp.py`` (seed 20261214, one draw of 65,536; float64,
cold start) as raw files plus ``meta.txt`` — on any machine: the FFI call is intercepted, the
kernel is not run. ``build`` compiles ``scripts/qp_cuda_driver.cu`` with the flags and register
cap of ``vfi_jax.qp.backends.cuda``, around ``vfi_jax/qp/csrc/qp_ipm.cu`` or ``--source`` (another
version of it, e.g. ``git show REV:vfi_jax/qp/csrc/qp_ipm.cu``, to compare versions in one run).
``run`` launches it (best and median of ``--reps`` launches, kernel time only) and prints a
JSON line; with ``--check`` it also reports the agreement of its statuses and iterations with
the XLA path (``backend="ipm"``) on the same problems. Profilers run the driver directly
(``scripts/profile_qp_cuda.sh``): Nsight Compute crashes inside the JAX process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import qp
from vfi_jax.qp.backends import cuda as qp_cuda
from vfi_jax.qp.problems import random_posture_qps

SEED, DRAW = 20261214, 65536
DRIVER = Path(__file__).parent / "qp_cuda_driver.cu"
ARGS = ("H", "q", "W", "soft", "ps", "A", "b", "lo", "hi", "x0", "obj0")
CONSTS = ("tol", "max_iter", "warm", "reg", "delta", "max_shift", "tol_inf", "theta", "theta2",
          "first_shift", "step_fraction")


def problems(size: int) -> dict:
    probs = random_posture_qps(np.random.default_rng(SEED), DRAW)
    return {k: jnp.asarray(v[:size], jnp.float64) for k, v in probs.items()}


def dump(out: Path, size: int) -> None:
    """Write the kernel's arguments for the first `size` benchmark problems to `out`."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "xla_reference.npz").unlink(missing_ok=True)  # run --check's cache of the old problems

    def save(*arrays, attrs):
        for name, a in zip(ARGS, arrays):
            np.ascontiguousarray(a, np.float64).tofile(out / f"{name}.bin")
        H, W, A = arrays[0], arrays[2], arrays[5]
        lines = [f"B {int(np.prod(H.shape[:-2]))}", f"m {W.shape[-2]}", f"p {A.shape[-2]}", f"n {H.shape[-1]}"]
        lines += [f"{k} {float(attrs[k])!r}" for k in CONSTS]
        (out / "meta.txt").write_text("\n".join(lines) + "\n")
        bshape = H.shape[:-2]
        n, m, P = H.shape[-1], W.shape[-2], A.shape[-2]
        return (np.zeros(bshape + (n + m,)), np.zeros(bshape + (P,)), np.zeros(bshape + (2 * m + n,)),
                np.zeros(bshape, np.int32), np.zeros(bshape, np.int32))

    def intercept(target, out_types, vmap_method):
        def call(*args, **attrs):
            return jax.pure_callback(lambda *a: save(*a, attrs=attrs), out_types, *args,
                                     vmap_method="broadcast_all")
        return call

    # the arguments only: no GPU, no build, no kernel
    qp_cuda.has_gpu = lambda: True
    qp_cuda.ffi_targets = lambda *a, **k: {jnp.dtype(jnp.float64): "dump", jnp.dtype(jnp.float32): "dump"}
    jax.ffi.ffi_call = intercept
    jax.block_until_ready(qp.solve_posture_qp(**problems(size), backend="cuda", chunk=None, devices=1))
    print(f"wrote the kernel's arguments for {size} problems to {out}")


def build(exe: Path, source: Path | None, defines: list[str], maxrreg: int | None) -> None:
    n, mr, p = qp_cuda.build_config(25, 64, 1)
    flags = [f for f in qp_cuda.FLAGS if f not in ("-shared", "-Xcompiler", "-fPIC")]
    maxrreg = qp_cuda.MAXRREG if maxrreg is None else maxrreg
    cmd = [qp_cuda.nvcc(), *flags, *qp_cuda.defines(n, mr, p, qp_cuda.H_SHARED, maxrreg),
           *(f"-D{d}" for d in defines)]
    if source is not None:
        cmd.append(f'-DQP_KERNEL_SOURCE="{source.resolve()}"')
    cmd += ["-o", str(exe), str(DRIVER)]
    run = subprocess.run(cmd, capture_output=True, text=True)
    print(" ".join(cmd))
    print("\n".join(line for line in (run.stdout + run.stderr).splitlines()
                    if "registers" in line or "spill" in line or "error" in line))
    if run.returncode:
        sys.exit(f"nvcc failed (exit {run.returncode})")


def run(exe: Path, data: Path, warps: int, reps: int, check: bool) -> None:
    out = subprocess.run([str(exe), str(data), str(warps), str(reps)], capture_output=True, text=True)
    if out.returncode:
        sys.exit(out.stderr)
    row = json.loads(out.stdout)
    it = np.fromfile(data / "iterations.bin", np.int32)
    status = np.fromfile(data / "status.bin", np.int32)
    row.update(exe=exe.name, solved=float(np.mean(status == 0)), it_mean=float(it.mean()),
               it_median=float(np.median(it)), it_max=int(it.max()))
    if check:  # against the XLA path on the same problems (computed once, kept in the data folder)
        ref = data / "xla_reference.npz"
        if not ref.exists():
            r = qp.solve_posture_qp(**problems(len(it)))
            np.savez(ref, iterations=np.asarray(r.iterations), status=np.asarray(r.status))
        with np.load(ref) as f:
            ref_it, ref_status = f["iterations"], f["status"]
        row.update(status_agree=float(np.mean(status == ref_status)),
                   iterations_agree=float(np.mean(it == ref_it)),
                   iterations_max_diff=int(np.abs(it - ref_it).max()))
    print(json.dumps(row), flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump")
    d.add_argument("dir", type=Path)
    d.add_argument("--size", type=int, default=DRAW)
    b = sub.add_parser("build")
    b.add_argument("exe", type=Path)
    b.add_argument("--source", type=Path, help="another version of vfi_jax/qp/csrc/qp_ipm.cu")
    b.add_argument("-D", dest="defines", action="append", default=[])
    b.add_argument("--maxrreg", type=int, help="nvcc -maxrregcount (default qp_cuda.MAXRREG; 0: none)")
    r = sub.add_parser("run")
    r.add_argument("exe", type=Path)
    r.add_argument("dir", type=Path)
    r.add_argument("--warps", type=int, default=qp_cuda.WARPS)
    r.add_argument("--reps", type=int, default=5)
    r.add_argument("--check", action="store_true")
    a = ap.parse_args()
    if a.cmd == "dump":
        dump(a.dir, a.size)
    elif a.cmd == "build":
        build(a.exe, a.source, a.defines, a.maxrreg)
    else:
        run(a.exe, a.dir, a.warps, a.reps, a.check)


if __name__ == "__main__":
    main()
