"""What a result was measured on: CPU, JAX device and package versions.

The benchmark scripts' JSON, ``plan.json`` and ``scripts/validate_all.py``'s JSON record
these, so a number can be traced to its machine and software.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform

PACKAGES = ("vfi_jax", "jax", "jaxlib", "numpy")


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def versions(packages=PACKAGES) -> dict:
    """{package: installed version or None} plus the Python version."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in packages:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def commit() -> str | None:
    """The git commit of the vfi_jax checkout this package runs from (``+dirty`` if tracked
    files differ from it), or None for an installed copy outside a repository."""
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "") if head else None


def device() -> dict:
    """JAX's default device (platform and kind, e.g. gpu / NVIDIA H100 80GB HBM3), how many of
    them batches are split over (``vfi_jax.devices``; on a CPU one per core) and the CPU."""
    import jax

    d = jax.devices()[0]
    return {"platform": d.platform, "kind": getattr(d, "device_kind", ""),
            "devices": jax.local_device_count(), "processor": cpu_model(), "cpu_count": os.cpu_count(),
            "host": platform.node()}


def machine(packages=PACKAGES) -> dict:
    """``device()`` and ``versions(packages)`` together, with the load average."""
    return {**device(), "load_average": os.getloadavg()[0], "versions": versions(packages)}


def memory_maps() -> tuple[int, int] | None:
    """(memory maps this process holds, the most the kernel allows: ``vm.max_map_count``), on
    Linux; None elsewhere. XLA's CPU compiler maps each compiled program's code in thousands of
    pieces (a posture ``expand``: about 5,000 to 10,000), and a process that goes past the
    limit dies in LLVM with a segmentation fault."""
    try:
        with open("/proc/self/maps") as f:
            held = sum(1 for _ in f)
        with open("/proc/sys/vm/max_map_count") as f:
            return held, int(f.read())
    except (OSError, ValueError):
        return None

