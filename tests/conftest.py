"""Shared fixtures and random generators for the test-suite (float64 throughout)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before any test module imports mujoco (rendering tests)
# two JAX CPU devices whatever the machine (vfi_jax.devices; set before vfi_jax is imported),
# so batches are split over devices in every test as on the 2-core CI machine
os.environ.setdefault("VFI_JAX_CPU_DEVICES", "2")
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    # a persistent compilation cache for this session only (before jax is imported): the
    # notebook kernels inherit it and reuse the planner's compiled expand instead of
    # compiling it again (≈ 30 s each; docs/installation.md on why it is not on for users)
    _cache = tempfile.mkdtemp(prefix="vfi-jax-test-xla-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

# property tests draw the same examples on every run, so a CI run is reproducible (a random
# draw once found a subnormal case on CI that local runs had never met, test_geometry);
# `pytest --hypothesis-profile explore` draws fresh examples to hunt for more
settings.register_profile("default", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("default")

import vfi_jax  # noqa: F401, E402  (enables float64)


@pytest.fixture(scope="session")
def flat(tmp_path_factory, worker_id):
    """(scenario, plan) of flat_ground, seed 0: planned once for the whole test run
    (test_planner and the test_sim_* modules check it). Under pytest-xdist the first
    worker to ask plans and saves it in the run's shared temporary folder; the others load
    it (a lossless round trip, test_saved_plan_round_trips) instead of planning it again.
    ``VFI_JAX_TEST_SHARED=DIR`` puts it in DIR instead, so that several pytest runs of one
    tree share it (.ci/run's two tiers, and its main job's `vfi-jax plan`, the same plan,
    which it copies there; never across trees: the plan is the code's output)."""
    from filelock import FileLock

    from vfi_jax.config.scenario import load_scenario
    from vfi_jax.plan import load_plan, save_plan
    from vfi_jax.planner import plan

    sc = load_scenario("flat_ground")
    shared = tmp_path_factory.getbasetemp()
    if worker_id != "master":  # each worker's base folder lies in the run's own folder
        shared = shared.parent
    if os.environ.get("VFI_JAX_TEST_SHARED"):
        shared = Path(os.environ["VFI_JAX_TEST_SHARED"])
        shared.mkdir(parents=True, exist_ok=True)
    with FileLock(str(shared / "flat_plan.lock")):
        if (shared / "flat_plan" / "plan.npz").exists():
            return sc, load_plan(shared / "flat_plan")
        p = plan(sc, seed=0)
        save_plan(p, shared / "flat_plan")
    return sc, p


def _memory_maps() -> int:
    """How many memory regions this process maps (0 where /proc is missing)."""
    try:
        with open(f"/proc/{os.getpid()}/maps") as f:
            return sum(1 for _ in f)
    except OSError:
        return 0


@pytest.fixture(autouse=True)
def _drop_compiled_programs():
    """Drop JAX's compiled programs once a worker maps more than 40,000 memory regions.
    Each XLA:CPU executable maps a few, and a worker that compiles for many tests otherwise
    passes Linux's vm.max_map_count (65,530) and segfaults in its next compile (seen on a
    2-core CI VM: 52,000 maps when test_planner's wall_walking compile crashed; test_qp
    alone reaches 45,000). Not lower: clearing within a module makes its later tests
    compile again."""
    yield
    if _memory_maps() > 40_000:
        import gc

        import jax

        jax.clear_caches()
        gc.collect()


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


@pytest.fixture(scope="module")
def sim():
    """The MuJoCo scene / validation settings (configs/sim/default.yaml), for the
    test_sim_* modules: module-scoped, so each module loads them once."""
    from vfi_jax.sim.scene import load_sim_config

    return load_sim_config()


@pytest.fixture(scope="module")
def short(flat):
    """(scenario, plan): the flat plan cut after its first two steps (a valid plan: the sim
    tests validate and replay it in seconds instead of the whole plan); once per module."""
    sc, p = flat
    return sc, p.first_steps(2)


def random_unit_quaternions(rng, n):
    """Uniform random unit quaternions (n, 4)."""
    r = rng.normal(size=(n, 4))
    return r / np.linalg.norm(r, axis=-1, keepdims=True)


def random_unit_vectors(rng, n):
    """Uniform random unit 3-vectors (n, 3)."""
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_poses(rng, n, scale=1.0):
    """Random unit dual quaternion poses (n, 8) and their (r, p)."""
    from vfi_jax import dq

    r = random_unit_quaternions(rng, n)
    p = scale * rng.normal(size=(n, 3))
    return np.asarray(dq.pose(r, p)), r, p


def contact_wrench_matrix(points, normals, friction, K=8):
    """Oracle data for equilibrium LPs (independent of vfi_jax.support): the wrench
    [f; p × f] (6, N K) per unit force along each edge of each contact's friction pyramid.
    The pyramid is the library's documented one: K edges n + μ (cos θ_k t1 + sin θ_k t2),
    t1 ∝ h × n with h = ẑ (x̂ if n is near ẑ), t2 = n × t1."""
    cols = []
    for p, n, mu in zip(points, normals, friction):
        h = np.array([0, 0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0, 0])
        t1 = np.cross(h, n)
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        for k in range(K):
            th = 2 * np.pi * k / K
            g = n + mu * (np.cos(th) * t1 + np.sin(th) * t2)
            cols.append(np.r_[g, np.cross(p, g)])
    return np.array(cols).T


def balanced(com_xy, points, normals, mu, cap, K=8):
    """Oracle (scipy's HiGHS, independent of vfi_jax.support): is there a force distribution in
    the linearised friction cones of ``contact_wrench_matrix``, each foot's normal force ≤ cap ·
    m g, that holds the robot with its CoM at com_xy? (m g = 1)"""
    import numpy as np
    from scipy.optimize import linprog

    W = contact_wrench_matrix(points, normals, mu, K)
    # Σ f = ẑ and Σ p × f = −c × (−ẑ) = (c_y, −c_x, 0): forces and moments balance gravity
    b = np.array([0, 0, 1.0, com_xy[1], -com_xy[0], 0.0])
    A_ub = np.kron(np.eye(len(points)), np.ones(K)) if np.isfinite(cap) else None
    b_ub = np.full(len(points), cap) if np.isfinite(cap) else None
    r = linprog(np.zeros(W.shape[1]), A_ub=A_ub, b_ub=b_ub, A_eq=W, b_eq=b, bounds=(0, None), method="highs")
    return r.status == 0



# The heaviest modules first: pytest-xdist's loadscope hands modules to the workers in
# collection order, so with the alphabetical order a heavy module (test_posture, test_qp) began
# last and the other worker waited for it at the end. Worker-seconds per module of the fast tier
# on the 2-core VM (2026-12-25, `--durations=0`), largest first; the rest keep their order after.
HEAVY_FIRST = ("test_qp.py", "test_posture.py", "test_collision_capsules.py", "test_analyse.py", "test_stats.py",
               "test_cvbfp.py", "test_qp_degenerate.py", "test_robot.py", "test_sim_validate.py", "test_support.py",
               "test_qp_kernel.py", "test_qp_separable.py", "test_planner.py", "test_geometry_exact.py", "test_dq.py",
               "test_sim_replay.py", "test_experiment.py", "test_pool.py", "test_reference_plans.py", "test_runs.py")


def pytest_collection_modifyitems(config, items):
    """The modules of ``HEAVY_FIRST`` first, in its order; the notebooks last: their kernels
    then find the planner's compiled expand in the session's compilation cache (written by
    test_planner's flat fixture) instead of compiling it again (measured: the planning
    notebook 146 s first, 87 s after). The sort is stable: each module keeps its order."""
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: (item.path.name == "test_notebooks.py", rank.get(item.path.name, len(rank))))
