"""Guide paths and the placement potential (paper §4.1 "tilting", §4.4).

A guide path is a polyline of waypoints, one per foot plus one for the torso, with a
desired torso orientation at each torso waypoint. Paths are padded to a fixed number of
waypoints W with a mask; a padded waypoint repeats the last real one, which makes its
segment degenerate (length 0) and harmless.

Placement potential of the foot of interest (§4.4)::

    U_F(q) = β D(p_F, p_U) + γ D(p_U, p_T)

with p_U the closest point of the foot's guide path to the foot position p_F and p_T the
end of the segment holding p_U. The segment choice is discrete and is frozen
(``stop_gradient``); the projection parameter is not, and its clamp to the segment is
straight-through (``_segment_params``), so autodiff gives J_U = β J_{pF,pU} + γ J_{pU,pT}
with J_{pF,pU} = 2 (p_F − p_U)ᵀ (I − ŝŝᵀ) J_{pF} (the point–line Jacobian; inside a
segment, by the envelope theorem, the exact derivative) and J_{pU,pT} = 2 (p_U − p_T)ᵀ ŝ ŝᵀ
J_{pF} — on the whole segment, its end points included.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import dq


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class GuidePath:
    """Per-foot and torso guide polylines, padded to W waypoints.

    Attributes:
        feet: (6, W, 3) foot waypoints (m), world frame.
        torso: (W, 3) torso waypoints (m).
        orientation: (W, 4) desired torso unit quaternion at each torso waypoint.
        n_feet_waypoints: (6,) int, real waypoints of each foot path (≥ 1).
        n_torso_waypoints: () int, real torso waypoints (≥ 1).
    """

    feet: jax.Array
    torso: jax.Array
    orientation: jax.Array
    n_feet_waypoints: jax.Array
    n_torso_waypoints: jax.Array
    n_waypoints: int = field(metadata=dict(static=True), default=0)


def _pad(points, W):
    points = np.asarray(points, dtype=float)
    if points.shape[0] > W:
        raise ValueError(f"guide path has {points.shape[0]} waypoints, more than the pad size {W}")
    pad = np.repeat(points[-1:], W - points.shape[0], axis=0)
    return np.concatenate([points, pad], axis=0)


def make_guide(feet, torso, orientation, n_waypoints=None) -> GuidePath:
    """Build a padded :class:`GuidePath`.

    Args:
        feet: sequence of 6 arrays (W_i, 3), the waypoints of each foot (m).
        torso: (W_t, 3) torso waypoints (m).
        orientation: (W_t, 4) unit quaternions, the desired torso orientation at each
            torso waypoint (the sign is made consistent along the path).
        n_waypoints: pad size W (default: the longest path).
    """
    feet = [np.asarray(f, dtype=float).reshape(-1, 3) for f in feet]
    torso = np.asarray(torso, dtype=float).reshape(-1, 3)
    orientation = np.asarray(orientation, dtype=float).reshape(-1, 4)
    if len(feet) != 6:
        raise ValueError(f"expected 6 foot paths, got {len(feet)}")
    if orientation.shape[0] != torso.shape[0]:
        raise ValueError("orientation needs one quaternion per torso waypoint")
    orientation = orientation / np.linalg.norm(orientation, axis=-1, keepdims=True)
    for i in range(1, orientation.shape[0]):  # same hemisphere as the previous waypoint
        if orientation[i] @ orientation[i - 1] < 0:
            orientation[i] = -orientation[i]
    W = n_waypoints or max([f.shape[0] for f in feet] + [torso.shape[0]])
    return GuidePath(
        feet=jnp.asarray(np.stack([_pad(f, W) for f in feet])),
        torso=jnp.asarray(_pad(torso, W)),
        orientation=jnp.asarray(_pad(orientation, W)),
        n_feet_waypoints=jnp.asarray([f.shape[0] for f in feet]),
        n_torso_waypoints=jnp.asarray(torso.shape[0]),
        n_waypoints=W,
    )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PolylinePoint:
    """The closest point of a polyline to a query point.

    Attributes:
        point: (..., 3) the closest point p_U (m).
        segment: (...,) int index k of the segment [w_k, w_{k+1}] holding it.
        s: (...,) the segment parameter in [0, 1] (p_U = w_k + s (w_{k+1} − w_k)).
        end: (..., 3) the segment's end point p_T = w_{k+1} (m).
    """

    point: jax.Array
    segment: jax.Array
    s: jax.Array
    end: jax.Array


def _segment_params(p, a, b):
    """Projection parameters of p onto segments [a, b]: (..., S) clamped to [0, 1].

    The value is clamped, the derivative is the unclamped one's (straight-through): at
    a waypoint the clamp would zero the progress term's gradient and stall U_F there —
    a foot that starts exactly on its first waypoint (or a round-off behind it) would
    never move. So p_U moves with p_F along the segment, as the Jacobian of §4.4 reads."""
    ab = b - a
    L2 = jnp.sum(ab**2, axis=-1)
    s = jnp.where(L2 > 0, jnp.sum((p[..., None, :] - a) * ab, axis=-1) / jnp.where(L2 > 0, L2, 1.0), 0.0)
    return s + jax.lax.stop_gradient(jnp.clip(s, 0.0, 1.0) - s)


def closest_point(p, waypoints, n_real) -> PolylinePoint:
    """Closest point of the polyline ``waypoints`` (W, 3) (first ``n_real`` real) to ``p``
    (3,). With a single waypoint the "segment" is that point and p_T = p_U.

    Ties go to the later segment, so progress along the path is preferred. The segment
    index is discrete and carries no gradient; the point and s are differentiable in p.
    """
    a, b = waypoints[:-1], waypoints[1:]
    W = waypoints.shape[0]
    s_all = _segment_params(jax.lax.stop_gradient(p), a, b)
    c_all = a + s_all[:, None] * (b - a)
    d2 = jnp.sum((c_all - p) ** 2, axis=-1)
    valid = jnp.arange(W - 1) < jnp.maximum(n_real - 1, 1)
    d2 = jnp.where(valid, d2, jnp.inf)
    # the last minimum (ties → later segment)
    k = (W - 2) - jnp.argmin(d2[::-1])
    k = jax.lax.stop_gradient(k)
    ak, bk = a[k], b[k]
    s = _segment_params(p, ak[None], bk[None])[0]
    return PolylinePoint(point=ak + s * (bk - ak), segment=k, s=s, end=bk)


def foot_potential(p_F, waypoints, n_real, beta, gamma, handover=0.0, pace=jnp.inf):
    """U_F = β D(p_F, p_U) + γ D(p_U, p_T) (m², §4.4) for one foot position p_F (3,).

    ``handover`` (m, static): where p_U lies within this distance of an *interior*
    waypoint ahead whose progress σ along the guide is at most ``pace`` (e.g. the
    slowest other foot's, :func:`slowest_progress`) plus ``handover`` over the guide's
    length, p_U and p_T are taken on the next segment instead (p_U its start while p_F
    is behind it). The paper's U_F is 0 at every interior waypoint and jumps to
    γ·(next segment's length)² just past it, so placement, which lowers U_F, parks the
    foot in front of the waypoint (docs/posture.md: chimney_walking's front feet). With
    0, short of ``pace``, or on a one-segment guide, this is the paper's U_F unchanged."""
    c = closest_point(p_F, waypoints, n_real)
    point, end = c.point, c.end
    if handover > 0:
        k = jnp.minimum(c.segment + 1, waypoints.shape[0] - 2)
        a, b = waypoints[k], waypoints[k + 1]
        nxt = a + _segment_params(p_F, a[None], b[None])[0] * (b - a)
        L = _segment_lengths(waypoints, n_real)
        total = jnp.maximum(jnp.sum(L), 1e-12)
        sigma_end = _length_to(L, c.segment + 1) / total
        # the others have come as far once within `handover` of it (two feet waiting at
        # their waypoints release each other)
        use = ((c.segment + 2 < n_real) & (jnp.sum((c.point - c.end) ** 2) < handover**2)
               & (sigma_end - handover / total <= pace))
        point, end = jnp.where(use, nxt, point), jnp.where(use, b, end)
    return beta * jnp.sum((p_F - point) ** 2) + gamma * jnp.sum((point - end) ** 2)


def foot_potential_and_jacobian(p_F, J_F, waypoints, n_real, beta, gamma, handover=0.0, pace=jnp.inf):
    """U_F and its Jacobian J_U (n,) = ∂U_F/∂p_F · J_F, for J_F (3, n) the foot's
    translation Jacobian."""
    U, g = jax.value_and_grad(foot_potential)(p_F, waypoints, n_real, beta, gamma, handover, pace)
    return U, g @ J_F


def _segment_lengths(waypoints, n_real):
    """Lengths (W−1,) of the real segments of a padded polyline (0 for padding)."""
    L = jnp.linalg.norm(waypoints[1:] - waypoints[:-1], axis=-1)
    return jnp.where(jnp.arange(L.shape[0]) < n_real - 1, L, 0.0)


def _length_to(L, k):
    """Arclength (m) from the first waypoint to waypoint ``k``, for segment lengths L (W−1,)."""
    return jnp.sum(jnp.where(jnp.arange(L.shape[0]) < k, L, 0.0))


def path_fraction(p, waypoints, n_real):
    """Progress σ ∈ [0, 1] of the closest point of the polyline to ``p`` (3,): its
    arclength over the path's length (1 for a path of zero length). No gradient."""
    c = closest_point(jax.lax.stop_gradient(p), waypoints, n_real)
    L = _segment_lengths(waypoints, n_real)
    before = _length_to(L, c.segment)
    total = jnp.sum(L)
    return jnp.where(total > 0, (before + c.s * L[c.segment]) / jnp.where(total > 0, total, 1.0), 1.0)


def point_at_fraction(waypoints, n_real, sigma):
    """The point (3,) at arclength σ·length along the polyline, σ ∈ [0, 1]: the first
    waypoint plus each segment's covered part (segments before the point count whole)."""
    L = _segment_lengths(waypoints, n_real)
    start = jnp.cumsum(L) - L
    a = jnp.clip(sigma, 0.0, 1.0) * jnp.sum(L)
    t = jnp.clip((a - start) / jnp.where(L > 0, L, 1.0), 0.0, 1.0)
    t = jnp.where(L > 0, t, 0.0)
    return waypoints[0] + jnp.sum(t[:, None] * (waypoints[1:] - waypoints[:-1]), axis=0)


def slowest_progress(guide: GuidePath, feet, mask, foot):
    """How far ``foot`` may be handed on (``foot_potential``'s ``pace``): the smallest
    progress σ (``path_fraction``) of the other feet in ``mask`` (6,) along their own
    guides, at the stance feet (6, 3). A foot waits at an interior waypoint of its guide
    (the paper's parking) until every other contact foot has come as far along its own;
    no foot runs ahead of the slowest. No other foot in the mask: +inf (no limit)."""
    sigma = jax.vmap(path_fraction)(feet, guide.feet, guide.n_feet_waypoints)
    others = mask & (jnp.arange(feet.shape[0]) != foot)
    return jnp.min(jnp.where(others, sigma, jnp.inf))


def torso_target(guide: GuidePath, feet, mask):
    """Where the torso belongs for a stance (3,): the point of the torso guide at the mean
    progress σ̄ (``path_fraction``) of the masked feet (6, 3) along their own guides — the
    torso keeps up with the feet (the shifting stage, docs/posture.md). No mask: σ̄ = 0."""
    sigma = jax.vmap(path_fraction)(feet, guide.feet, guide.n_feet_waypoints)
    n = jnp.sum(mask)
    mean = jnp.sum(jnp.where(mask, sigma, 0.0)) / jnp.maximum(n, 1)
    return jax.lax.stop_gradient(point_at_fraction(guide.torso, guide.n_torso_waypoints, mean))


def _slerp(q0, q1, t):
    """Spherical interpolation of unit quaternions (same hemisphere), NaN-safe."""
    c = jnp.clip(jnp.sum(q0 * q1), -1.0, 1.0)
    near = c > 1.0 - 1e-9
    theta = jnp.arccos(jnp.where(near, 0.0, c))
    st = jnp.sin(jnp.where(near, 1.0, theta))
    w0 = jnp.where(near, 1.0 - t, jnp.sin((1.0 - t) * theta) / st)
    w1 = jnp.where(near, t, jnp.sin(t * theta) / st)
    q = w0 * q0 + w1 * q1
    return q / jnp.linalg.norm(q)


def desired_orientation(guide: GuidePath, torso_position):
    """Desired torso orientation (4,) at the closest point of the torso guide path to
    ``torso_position`` (3,): slerp between the orientations of the segment's waypoints
    (§4.1, "preventing robot tilting"). No gradient flows through it (a target)."""
    c = closest_point(jax.lax.stop_gradient(torso_position), guide.torso, guide.n_torso_waypoints)
    k, s = c.segment, c.s
    return jax.lax.stop_gradient(_slerp(guide.orientation[k], guide.orientation[k + 1], s))


def torso_axis_lines(r):
    """World-frame lines of the torso's x, y, z axes (3, 8) through the origin for the
    rotation ``r`` (4,) — only their directions matter for the angle distance of eq. (14)."""
    axes = jnp.eye(3, dtype=r.dtype)
    return dq.line(dq.rotate(r[None], axes), jnp.zeros((3, 3), r.dtype))
