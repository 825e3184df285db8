"""The posture generator's values: parameters, the problem, stances, results and statuses.

``PostureParams`` (static, hashable: part of the compiled function's key, but for the
``DATA_PARAMS`` a ``Problem`` carries as data) are read from ``configs/planner/*.yaml`` by
``vfi_jax.config.planner``; ``Problem`` (built by ``make_problem``), ``Stance`` and
``PostureResult`` are pytrees (leading batch axes under ``expand``). Stage indices:
``LIFT, SHIFT, TRANSITION, PLACE = 0, 1, 2, 3`` (``PostureResult.stage``, ``stage_steps``).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp

from vfi_jax.environment import Environment
from vfi_jax.guide import GuidePath
from vfi_jax.robot import Robot
from vfi_jax.support import SupportParams

LIFT, SHIFT, TRANSITION, PLACE = 0, 1, 2, 3


class PostureStatus(enum.IntEnum):
    """Outcome of one posture-generator call (``PostureResult.status``)."""

    SUCCESS = 0
    TAU_MIN = 1  # no valid step down to τ_min (§5.1)
    STEP_LIMIT = 2  # a stage's evaluation limit was reached
    QP_FAILURE = 3  # the QP solver did not return a solution
    NOT_IN_CONTACT = 4  # placement converged with the foot off the surface
    NO_SUPPORT = 5  # no static equilibrium without the FOI: it cannot be lifted
    TRAJECTORY_FULL = 6  # the trajectory buffer is full
    INVALID_START = 7  # q0 violates the non-inflated constraints or the FOI is not in contact
    RUNNING = -1  # internal: the loop has not finished


@dataclass(frozen=True)
class PostureParams:
    """Gains, limits and tolerances of the posture generator (``configs/planner``).

    Units: m, rad, s. See docs/posture.md for the measured choice of each value.
    """

    eta_d: float = 4.0  # VFI gain η_d (1/s)
    b_d: float = 1e-3  # buffer b_d (m; angles: tilt_buffer)
    d_safe: float = 5e-3  # clearance of robot bodies from obstacle faces (m)
    r_sphere: float = 4e-3  # R_sphere, no-sliding radius (m); feet may sink this far
    foot_clearance: float = 0.01  # extra clearance between feet in (9) (m)
    # CoM kept this far inside the support polygon (m); data in a Problem (Problem.balance_margin; None here)
    balance_margin: float | None = 5e-3
    # κ: support polygons use κ μ, so a stance never needs more than κ of the friction (ours)
    friction_margin: float = 1.0
    tilt_max: float = 0.35  # maximum torso tilt from the guide's orientation (rad)
    tilt_buffer: float = 0.01  # (rad)
    # h of (17): the placed foot centre within h of π_con (m); ≤ R_sphere/√3 (vfi_jax.config.planner checks it)
    contact_height: float = 2e-3
    tau_max: float = 0.1  # (s)
    tau_min: float = 0.02  # (s)
    delta_tau: float = 0.02  # (s)
    tau_eta: float = 0.5  # η_o = τ_η / τ
    task_speed: float = 0.2  # cap on the point speed a task asks for (m/s), see stages.task
    lam: float = 0.05  # damping λ of (7)
    alpha: float = 10.0  # slack weight α of (7)
    beta: float = 1.0  # β of U_F
    gamma: float = 0.5  # γ of U_F
    # U_F hands a foot on to the next guide segment this close to an interior waypoint no other foot is
    # behind (m; 0: the paper's)
    waypoint_handover: float = 0.02
    lift_steps: int = 60  # evaluation limits (accepted steps per stage)
    shift_steps: int = 40  # at most this many shifting steps (0: no shifting stage)
    shift_tol: float = 5e-3  # shifting ends this close to the torso target (m)
    transition_steps: int = 150
    place_steps: int = 150
    max_attempts: int = 800  # QP (6) solves per call
    # decrease (m²) of U_F (placement) or ‖p − p*‖² (shifting) under which a step "stalls"
    place_tol: float = 1e-7
    place_stall: int = 5  # consecutive stalled steps that end placement or shifting
    trajectory_length: int = 400  # T, samples in the trajectory buffer
    blocking: tuple = (-1, 0, 1, -1, 3, 4)  # blocking foot of each leg (-1: none), §4.3
    contact_rows: str = "linear"  # "linear": (11) as a cube, (17) as a slab; "squared": as printed
    # QP (6) keeps the collision rows (8) of this many (point, face) pairs nearest to contact (0: all);
    # the validity check of a step keeps all of them
    collision_rows: int = 64
    # (8): "capsules", the link capsules, foot spheres and trunk box against each box obstacle by exact
    # distances (its edges and corners too), the points against the single faces (half-spaces) only;
    # "points", the robot's points against the obstacle faces Π_obj(q) (the paper's reading, `paper` preset)
    collision: str = "capsules"
    # (9): "capsules", the robot's self_collision.pairs (links, feet and the trunk box, exact capsule
    # distances, d_safe apart; feet foot_clearance apart), of which QP (6) keeps the self_collision_rows
    # nearest to contact and the validity check all; "feet", the foot spheres' 15 pairs (`paper` preset)
    self_collision: str = "capsules"
    self_collision_rows: int = 16
    # every accepted step's static joint torques within this fraction of the actuators' limit, over the
    # force distributions of its holding contacts (vfi_jax.torques; a validity check: inf, off)
    torque_ratio: float = math.inf
    qp_backend: str = "ipm"  # vfi_jax.qp.solve_posture_qp's backend: ipm, pallas, cuda (GPU) or jaxopt_osqp
    qp_linalg: str = "auto"  # Newton-matrix factorisation of the IPM (vfi_jax.qp.cholesky; "auto": qp's default)
    qp_compact: bool = True  # vmapped batches compact their unfinished calls and QP solves (vfi_jax.batching)
    qp_restart: bool = False  # restart a QP stopped by its iteration cap with robust steps (vfi_jax.qp)
    support: SupportParams = field(default_factory=lambda: SupportParams(max_normal_force=1.0))

    @property
    def foot_d_safe(self) -> float:
        """Feet may sink R_sphere into a surface (their stance tolerance), so that a
        released foot starts valid and a placed one may rest on its surface."""
        return -self.r_sphere


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Problem:
    """Everything a posture-generator call needs besides the node: robot, environment,
    guide path and parameters. Build it with :func:`make_problem`.

    balance_margin: () the CoM's distance inside the support polygon (m;
        ``PostureParams.balance_margin``), as data rather than a constant of the compiled call,
        so that scenarios that differ only in it share one compiled call and one batch
        (``vfi_jax.pool``; docs/pool.md).
    params: the static parameters, whose ``DATA_PARAMS`` fields are None (their values are
        the data fields above).
    """

    robot: Robot
    env: Environment
    guide: GuidePath
    balance_margin: jax.Array
    params: PostureParams = field(metadata=dict(static=True))


DATA_PARAMS = ("balance_margin",)  # PostureParams fields a Problem carries as data


def compiled_params(params: PostureParams) -> PostureParams:
    """``params`` as a Problem holds them: the ``DATA_PARAMS`` fields None, so parameters
    that differ only there compile to one call."""
    return dataclasses.replace(params, balance_margin=None)


def make_problem(robot: Robot, env: Environment, guide: GuidePath, params: PostureParams | None = None) -> Problem:
    """The Problem of (robot, env, guide) under ``params`` (default ``PostureParams()``)."""
    params = params or PostureParams()
    return Problem(robot, env, guide, jnp.asarray(params.balance_margin, jnp.float64), compiled_params(params))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Stance:
    """Contacts of the feet (leading batch axes allowed).

    Attributes:
        feet: (6, 3) stance positions p_d of the foot centres (m): on the contact plane,
            one foot radius off the surface.
        normals: (6, 3) outward unit normals of the contact surfaces.
        in_contact: (6,) bool.
        surface: (6,) int surface index (-1: none).
    """

    feet: jax.Array
    normals: jax.Array
    in_contact: jax.Array
    surface: jax.Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PostureResult:
    """Result of one call (leading batch axes under ``expand``).

    Attributes:
        status: () int, a ``PostureStatus``. success: () bool.
        q: (25,) final configuration — the witness posture when successful.
        stance: the new stance (the FOI on the target surface when successful).
        trajectory: (T, 25) accepted configurations, q0 first; rows past ``length``
            repeat the last one. trajectory_stage: (T,) int stage of each sample.
        length: () int, valid samples. stage: () int, the stage reached.
        qp_solves: () int, QPs (6) and (19) solved. backoffs: () int, τ reductions.
        stage_steps: (4,) accepted steps per stage (lift, shift, transition, place). potential: () final U_F (m²).
    """

    status: jax.Array
    success: jax.Array
    q: jax.Array
    stance: Stance
    trajectory: jax.Array
    trajectory_stage: jax.Array
    length: jax.Array
    stage: jax.Array
    qp_solves: jax.Array
    backoffs: jax.Array
    stage_steps: jax.Array
    potential: jax.Array
