"""Backend ``"cuda"``: the posture QP's interior-point method as one CUDA kernel, one warp per
problem (XLA FFI).

The ``"pallas"`` backend (``vfi_jax.qp.backends.pallas``) runs ``ipm.IPM`` for the posture
structure as one fused Pallas (Triton) program per problem; ``vfi_jax/qp/csrc/qp_ipm.cu`` is
the same method, ported step for step, as a CUDA kernel in which one warp solves one
problem: each lane holds one velocity and ⌈m/32⌉ rows, W, A and each iteration's Cholesky
factor sit in the warp's shared memory (H is read from global memory), the Newton matrix's
product Wᵀ diag(ω) W is formed on the FP64 tensor cores and factored in registers (lane i
holds row i), and every reduction is a butterfly of warp shuffles. Each warp stops at its
own convergence. docs/qp.md ("The CUDA kernel") gives its speed on an H100 against the XLA
path, and its agreement with it.

The shared library is built on first use with ``nvcc`` (on PATH, or ``$CUDA_HOME/bin``):
``-O3 -arch=sm_90`` with no fast math (the float64 accuracy), against the XLA FFI headers of
the installed jax (``jax.ffi.include_dir()``), one library per configuration (n velocities,
compiled in; rows per lane; equalities; the settings below; ``IPMSettings.shift_growth``),
cached under ``$VFI_JAX_CACHE`` or ``~/.cache/vfi_jax`` keyed by a hash of the source, the
flags, nvcc's version and jax's version. ptxas's resource report
(registers, spills, shared memory) is kept beside it (``ptxas_report``). The library is
loaded with ctypes and its handlers registered with ``jax.ffi.register_ffi_target`` for
the CUDA platform; ``solve`` calls them with ``jax.ffi.ffi_call`` (vmappable: the batch
axes are the kernel's problems).

Chosen in ``solve_posture_qp`` by ``backend="cuda"`` (the posture QP only, no ``restart``);
the method's other constants (``IPMSettings``) are FFI attributes of each call. Measurements
and the agreement with the XLA path are in docs/qp.md ("The CUDA kernel").
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
from pathlib import Path
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax.qp.kkt import Posture, Problem, Solution
from vfi_jax.qp.settings import IPMSettings

SOURCE = Path(__file__).parent.parent / "csrc" / "qp_ipm.cu"
FLAGS = ("-O3", "-arch=sm_90", "-std=c++17", "-shared", "-Xcompiler", "-fPIC", "-Xptxas", "-v")
# build and launch settings, read when a call is traced (docs/qp.md, "The CUDA kernel")
WARPS = 1  # warps (problems) per thread block (measured: 1 faster than 2 at the register cap 168)
H_SHARED = False  # H in shared memory too (measured: reading it from global memory is faster)
MAXRREG = 168  # nvcc's -maxrregcount (None: ptxas's own choice; 168: 3 warps a scheduler, 12 an SM)
MAX_P = 4  # equalities a build supports: p is padded to 1, 2 or 4
SHARED_LIMIT = 227 * 1024  # dynamic shared memory one block may opt in to on sm_90 (H100, H200)


def nvcc() -> str:
    """The path of nvcc: on PATH, else ``$CUDA_HOME/bin/nvcc``; a RuntimeError if neither."""
    found = shutil.which("nvcc")
    home = os.environ.get("CUDA_HOME") or os.environ.get("CUDA_PATH")
    if found is None and home and (Path(home) / "bin" / "nvcc").is_file():
        found = str(Path(home) / "bin" / "nvcc")
    if found is None:
        raise RuntimeError("backend='cuda' needs the CUDA compiler nvcc (on PATH or in $CUDA_HOME/bin); "
                           "none was found")
    return found


def has_gpu() -> bool:
    """Whether jax has a CUDA device."""
    try:
        return any(d.platform == "gpu" for d in jax.devices())
    except RuntimeError:
        return False


def available() -> tuple[bool, str]:
    """(usable, why not): nvcc found and a CUDA device present."""
    try:
        nvcc()
    except RuntimeError as e:
        return False, str(e)
    if not has_gpu():
        return False, "backend='cuda' needs a CUDA GPU; jax has none"
    return True, ""


def _cache_dir() -> Path:
    root = os.environ.get("VFI_JAX_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "vfi_jax")
    return Path(root) / "qp_cuda"


def build_config(n: int, m: int, p: int) -> tuple[int, int, int]:
    """(n, rows per lane MR, padded equalities P) of a build for n velocities, m rows and p
    equalities (n is compiled in: the loops over the velocities have constant bounds)."""
    if n > 32:
        raise ValueError(f"backend 'cuda' supports at most 32 velocities, got {n}")
    if p > MAX_P:
        raise ValueError(f"backend 'cuda' supports at most {MAX_P} equalities, got {p}")
    mr, P = max(1, -(-m // 32)), 1 if p <= 1 else 2 if p == 2 else 4
    need = shared_bytes(n, mr, P, bool(H_SHARED)) * WARPS
    if need > SHARED_LIMIT:
        raise ValueError(
            f"backend 'cuda': a problem of {m} rows needs {need // 1024} KiB of shared memory per block, "
            f"more than the {SHARED_LIMIT // 1024} KiB a Hopper SM gives one block; use backend 'ipm' "
            f"(the XLA path) for problems of more than {max_rows(n, P)} rows")
    return n, mr, P


def shared_bytes(n: int, mr: int, p: int, h_shared: bool = False) -> int:
    """Bytes of shared memory one warp's problem takes (float64): W (32 mr × (n | 1)), the
    Cholesky factor and A (n and p rows of stride 33), and H where it is kept there —
    ``smem_words`` of qp_ipm.cu."""
    return 8 * (32 * mr * (n | 1) + n * 33 + p * 33 + 32 * 33 * int(h_shared))


def max_rows(n: int = 25, p: int = 1) -> int:
    """The most rows the kernel takes for n velocities and p equalities (one warp a block)."""
    mr = 1
    while shared_bytes(n, mr + 1, p, bool(H_SHARED)) * WARPS <= SHARED_LIMIT:
        mr += 1
    return 32 * mr


def defines(n: int, mr: int, p: int, h_shared: bool = False, maxrreg: int | None = None,
            shift_growth: float = IPMSettings.shift_growth) -> tuple[str, ...]:
    """nvcc's defines (and register cap) of a build: n velocities, MR rows per lane, P
    equalities, H in shared memory or not, a register cap or none, and the dynamic shift's
    factor (``IPMSettings.shift_growth``, compiled in)."""
    out: tuple[str, ...] = (f"-DQP_N={n}", f"-DQP_MR={mr}", f"-DQP_P={p}", f"-DQP_H_SHARED={int(h_shared)}",
           f"-DQP_SHIFT_GROWTH={float(shift_growth)!r}")
    if maxrreg:
        out += (f"-DQP_MAXRREG={int(maxrreg)}", f"-maxrregcount={int(maxrreg)}")
    return out


def build(n: int, mr: int, p: int, h_shared: bool = False, maxrreg: int | None = None,
          shift_growth: float = IPMSettings.shift_growth) -> Path:
    """The shared library for n velocities, MR rows per lane and P equalities (H in shared
    memory or not; a register cap or none; the shift's factor), compiled if not cached. Its
    ptxas report is ``<library>.ptxas.txt``."""
    compiler = nvcc()
    version = subprocess.run([compiler, "--version"], capture_output=True, text=True).stdout
    include = jax.ffi.include_dir()
    flags = defines(n, mr, p, h_shared, maxrreg, shift_growth)
    key = hashlib.sha256("\0".join([SOURCE.read_text(), *FLAGS, *flags, version, jax.__version__,
                                    include]).encode()).hexdigest()[:16]
    out = _cache_dir() / f"qp_ipm_n{n}_mr{mr}_p{p}_h{int(h_shared)}_r{maxrreg or 0}_{key}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    cmd = [compiler, *FLAGS, *flags, "-I", include, "-o", str(tmp), str(SOURCE)]
    run = subprocess.run(cmd, capture_output=True, text=True)
    report = out.with_name(out.name + ".ptxas.txt")
    report.write_text(" ".join(cmd) + "\n" + run.stdout + run.stderr)
    if run.returncode != 0:
        raise RuntimeError(f"nvcc failed building {SOURCE.name} (exit {run.returncode}):\n{run.stderr[-4000:]}")
    os.replace(tmp, out)
    return out


def ptxas_report(n: int = 25, m: int = 64, p: int = 1, h_shared: bool | None = None,
                 maxrreg: int | None | Literal["default"] = "default") -> str:
    """ptxas's resource report (registers, spills, stack) of the build for n velocities, m
    rows, p equalities (the module's settings unless given)."""
    so = build(*build_config(n, m, p), H_SHARED if h_shared is None else h_shared,
               MAXRREG if maxrreg == "default" else maxrreg)
    return so.with_name(so.name + ".ptxas.txt").read_text()


@functools.cache
def ffi_targets(n: int, mr: int, p: int, h_shared: bool = False, maxrreg: int | None = None,
                shift_growth: float = IPMSettings.shift_growth) -> dict:
    """Load the library of a configuration (``build``'s arguments) and register its handlers:
    dtype → target name."""
    lib = ctypes.cdll.LoadLibrary(str(build(n, mr, p, h_shared, maxrreg, shift_growth)))
    names = {}
    for dtype, sym in ((jnp.float64, "qp_ipm_f64"), (jnp.float32, "qp_ipm_f32")):
        name = f"vfi_jax_qp_ipm_n{n}_mr{mr}_p{p}_h{int(h_shared)}_r{maxrreg or 0}_g{shift_growth:g}_{sym[-3:]}"
        jax.ffi.register_ffi_target(name, jax.ffi.pycapsule(getattr(lib, sym)), platform="CUDA")
        names[jnp.dtype(dtype)] = name
    return names


def check(kkt, settings: IPMSettings) -> None:
    """A ValueError unless the problem has the posture structure and no restart is asked
    for (this backend's limits; checked before anything is built)."""
    if not isinstance(kkt, Posture) or settings.restart:
        raise ValueError("backend 'cuda' solves solve_posture_qp's problems, without restart")


def solve(kkt: Posture, problem: Problem, settings: IPMSettings) -> Solution:
    """Solve one posture problem by the CUDA kernel: the arguments and ``Solution`` of the
    ``"pallas"`` backend's ``solve`` (resolved ``settings``: tol, max_iter; the method's
    constants). Vmapped, the batch axes become the kernel's problems.

    kkt.H (n, n), kkt.W (m, n), kkt.soft, kkt.p_s (m,); problem.q (n + m,) (its slack part
    is 0); A (p, n + m) (0 on the slacks), b (p,); lo, hi (m + n + m,): rows, velocities,
    slacks; x0 (n + m,) or None (cold start); obj0 the objective's constant. n ≤ 32, p ≤ 4.
    """
    check(kkt, settings)
    q, A, b, lo, hi, x0 = problem.q, problem.A, problem.b, problem.lo, problem.hi, problem.x0
    H, p_s, W, soft = kkt.H, kkt.p_s, kkt.W, kkt.soft
    n, m, p = H.shape[-1], W.shape[0], b.shape[0]
    dtype = jnp.dtype(q.dtype)
    _, mr, P = build_config(n, m, p)  # the shape's limits first: a ValueError on any machine
    if not has_gpu():
        raise RuntimeError("backend='cuda' needs a CUDA GPU; jax has none")
    target = ffi_targets(n, mr, P, bool(H_SHARED), MAXRREG, settings.shift_growth)[dtype]
    A_n = jnp.zeros((P, n), dtype).at[:p].set(A[:, :n])
    b_p = jnp.zeros((P,), dtype).at[:p].set(b)
    eps = float(jnp.finfo(dtype).eps)
    theta = settings.theta(x0 is not None)
    assert settings.max_iter is not None, "solve takes resolved settings"
    attrs = dict(
        tol=np.float64(settings.tol), max_iter=np.int32(settings.max_iter), warm=np.int32(x0 is not None),
        reg=np.float64(settings.reg(eps)), delta=np.float64(settings.delta(eps)),
        max_shift=np.float64(settings.max_shift(dtype)), tol_inf=np.float64(settings.tol_inf()),
        theta=np.float64(theta), theta2=np.float64(theta**2), first_shift=np.float64(settings.first_shift(eps)),
        step_fraction=np.float64(settings.step_fraction), warps=np.int32(WARPS))
    x0 = jnp.zeros((n + m,), dtype) if x0 is None else x0
    out_types = (jax.ShapeDtypeStruct((n + m,), dtype), jax.ShapeDtypeStruct((P,), dtype),
                 jax.ShapeDtypeStruct((2 * m + n,), dtype), jax.ShapeDtypeStruct((), jnp.int32),
                 jax.ShapeDtypeStruct((), jnp.int32))
    call = jax.ffi.ffi_call(target, out_types, vmap_method="broadcast_all")
    x, y, zc, it, status = call(H, q[:n], W, soft, p_s, A_n, b_p, lo, hi, x0, jnp.asarray(problem.obj0, dtype),
                                **attrs)
    return Solution(x=x, y=y[:p], z_u=jnp.maximum(zc, 0), z_l=jnp.maximum(-zc, 0), iterations=it, status=status)
