"""The environment as planes: obstacle faces, contact surfaces, and the
configuration-dependent obstacle set Π_obj(q) (paper §4.1, §4.3).

Conventions
-----------
- Every plane is a dual quaternion n + εd (:func:`vfi_jax.dq.plane`), and the signed
  distance ⟨t, n⟩ − d is positive on the side the normal points to.
- **Obstacle faces** point into free space: a robot point t is safe w.r.t. face j when
  ⟨t, n_j⟩ − d_j ≥ d_safe.
- **Contact surfaces** are bounded convex patches: a plane π_con whose normal points into
  free space and boundary planes Π_bound whose normals point *out of* the patch, so a
  point projects inside the patch iff its distance to every boundary plane is ≤ 0.

Non-convex free space, Π_obj(q)
-------------------------------
Planes are infinite, so a free space such as a ledge or an outside corner cannot be the
positive side of all faces at once. Each convex obstacle {x : ⟨x, n_i⟩ − d_i ≤ 0 ∀i}
therefore lists, for each face j, *activation planes* — the obstacle's other faces — and
face j belongs to Π_obj for a robot point t only while t is behind all of them::

        free            |  face "side" (n = +y) active only below z = 0
     ───────────────────┘
     face "top" (n = +z)    active only for y < 0
     obstacle (y < 0, z < 0)

For a point outside the obstacle every active face has a positive distance, and for a
point inside all faces are active and violated, so "no active face is crossed" is exactly
"not inside". A plane with no activation planes (an infinite floor or wall) is always
active. Activation is evaluated per robot point from the current configuration, so the
selection is a pure function of q (``active_obstacles``). Limitation: points are
checked, not whole segments, so a link can cut a box's edge between its endpoints. The
faces of a box therefore also remember the box (``Face.box``), and the environment keeps
the boxes (``Environment.boxes``) for the exact model (``posture.collision: capsules``),
which measures each link's distance to each box, edges and corners included.

All arrays are padded to fixed counts with boolean masks, so environments of different
sizes share compiled code.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import dq


@dataclass(frozen=True)
class Face:
    """One obstacle face (NumPy-side description).

    Attributes:
        normal: (3,) unit normal pointing into free space.
        point: (3,) a point on the face (m).
        activation: list of (normal, point) planes; the face is active for robot points on
            their non-positive side. Empty: always active.
        name: label for messages and plots.
    """

    normal: np.ndarray
    point: np.ndarray
    activation: tuple = ()
    name: str = ""
    box: tuple | None = None  # ((lower), (upper)) of the axis-aligned box it bounds, if any


@dataclass(frozen=True)
class Surface:
    """A bounded convex contact patch (NumPy-side description).

    Attributes:
        normal: (3,) unit normal pointing into free space.
        vertices: (V, 3) patch corners, counter-clockwise seen from the free side (m).
        friction: Coulomb friction coefficient μ.
        name: label.
    """

    normal: np.ndarray
    vertices: np.ndarray
    friction: float = 1.0
    name: str = ""


def _unit(v, what):
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"{what}: expected a non-zero finite 3-vector, got {v.tolist()}")
    return v / n


def convex_obstacle(faces, name=""):
    """Faces of one convex obstacle, given as (normal, point) pairs with normals pointing
    out of the obstacle; each face is activated by all the others (see module docs)."""
    faces = [(_unit(n, f"{name} face {i} normal"), np.asarray(p, float)) for i, (n, p) in enumerate(faces)]
    return [
        Face(n, p, tuple(f for k, f in enumerate(faces) if k != j), f"{name}[{j}]")
        for j, (n, p) in enumerate(faces)
    ]


def box_obstacle(lower, upper, name=""):
    """An axis-aligned box obstacle [lower, upper] (m) as six activated faces."""
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    faces = []
    for axis in range(3):
        e = np.eye(3)[axis]
        faces.append((e, hi))
        faces.append((-e, lo))
    box = (tuple(lo.tolist()), tuple(hi.tolist()))
    return [dataclasses.replace(f, box=box) for f in convex_obstacle(faces, name)]


def rectangle_surface(centre, normal, u_axis, half_extents, friction=1.0, name=""):
    """A rectangular contact patch centred at ``centre`` with edges along ``u_axis`` and
    normal × u_axis, of half sizes ``half_extents`` (2,) in m."""
    n = _unit(normal, f"{name} normal")
    u = np.asarray(u_axis, float)
    u = _unit(u - (u @ n) * n, f"{name} u_axis")
    v = np.cross(n, u)
    c = np.asarray(centre, float)
    a, b = half_extents
    verts = np.stack([c - a * u - b * v, c + a * u - b * v, c + a * u + b * v, c - a * u + b * v])
    return Surface(n, verts, float(friction), name)


def boundary_planes(surface: Surface):
    """The planes Π_bound of a patch: through each edge, perpendicular to the patch,
    normals pointing outward; returns normals (V, 3) and points (V, 3)."""
    v = np.asarray(surface.vertices, float)
    e = np.roll(v, -1, axis=0) - v
    out = np.cross(e, surface.normal)
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return out, v


def inset_surface(surface: Surface, margin: float) -> Surface:
    """The patch shrunk by ``margin`` (m): every edge moved ``margin`` inward in the patch's
    plane (the points of the patch at least ``margin`` from its boundary). Raises
    ValueError when the patch is too small for the margin."""
    if margin == 0:
        return surface
    out, v = boundary_planes(surface)
    e = np.roll(v, -1, axis=0) - v
    corners: list[np.ndarray] = []
    for k in range(len(v)):  # vertex k joins edge k − 1 and edge k, both moved inward
        # v_k − m out_{k−1} + s e_{k−1} = v_k − m out_k + t e_k  (least squares, in the plane)
        st = np.linalg.lstsq(np.stack([e[k - 1], -e[k]], axis=1), margin * (out[k - 1] - out[k]), rcond=None)[0]
        corners.append(v[k] - margin * out[k - 1] + st[0] * e[k - 1])
    inset = np.stack(corners)
    e_in = np.roll(inset, -1, axis=0) - inset
    if np.any(np.einsum("kj,kj->k", e_in, e) <= 0):  # an edge vanished or turned over
        raise ValueError(f"patch {surface.name!r} is too small for an inset of {margin} m")
    return Surface(surface.normal, inset, surface.friction, surface.name)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Environment:
    """Padded planes of an environment (all arrays, vmappable).

    Attributes:
        obstacles: (P, 8) obstacle face planes, normals into free space.
        obstacle_mask: (P,) bool, real faces.
        activation: (P, A, 8) activation planes of each face.
        activation_mask: (P, A) bool.
        surfaces: (S, 8) contact planes π_con.
        surface_mask: (S,) bool, real surfaces.
        bounds: (S, V, 8) boundary planes Π_bound, normals out of the patch.
        bounds_mask: (S, V) bool.
        centroids: (S, 3) patch centroids (m), for the line l_con (§4.3).
        friction: (S,) μ of each surface.
        boxes: (K, 2, 3) the axis-aligned box obstacles [lower, upper] (m), whose faces are
            among ``obstacles`` too (exact distances: ``posture.collision: capsules``).
        box_mask: (K,) bool, real boxes.
        face_of_box: (P,) bool, the faces that bound one of ``boxes``.
    """

    obstacles: jax.Array
    obstacle_mask: jax.Array
    activation: jax.Array
    activation_mask: jax.Array
    surfaces: jax.Array
    surface_mask: jax.Array
    bounds: jax.Array
    bounds_mask: jax.Array
    centroids: jax.Array
    friction: jax.Array
    boxes: jax.Array
    box_mask: jax.Array
    face_of_box: jax.Array

    @property
    def n_obstacles(self) -> int:
        return self.obstacles.shape[-2]

    @property
    def n_surfaces(self) -> int:
        return self.surfaces.shape[-2]


def _plane_np(n, p):
    n, p = np.asarray(n, float), np.asarray(p, float)
    return np.r_[0.0, n, n @ p, 0.0, 0.0, 0.0]


def _padding_plane():
    """A padded plane: normal +z through the origin, always masked out."""
    return _plane_np([0.0, 0.0, 1.0], [0.0, 0.0, 0.0])


def make_environment(faces, surfaces, n_obstacles=None, n_activation=None, n_surfaces=None, n_bounds=None,
                     n_boxes=None):
    """Pad lists of :class:`Face` and :class:`Surface` into an :class:`Environment`; the
    boxes are those the faces bound (``Face.box``, in order of first appearance).

    Pad sizes default to the counts given (at least 1 each) — pass larger ones to share
    compiled code between environments.
    """
    faces, surfaces = list(faces), list(surfaces)
    box_list = list(dict.fromkeys(f.box for f in faces if f.box is not None))
    K = n_boxes or max(1, len(box_list))
    if len(box_list) > K:
        raise ValueError(f"environment has {len(box_list)} boxes, pad size {K}")
    boxes = np.tile(np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]) * 1e3, (K, 1, 1))  # padding: far below
    boxes[:, :, 2] -= 1e4
    boxes[:len(box_list)] = np.asarray(box_list, float).reshape(-1, 2, 3)
    box_mask = np.arange(K) < len(box_list)
    P = n_obstacles or max(1, len(faces))
    A = n_activation or max([1] + [len(f.activation) for f in faces])
    S = n_surfaces or max(1, len(surfaces))
    V = n_bounds or max([3] + [len(s.vertices) for s in surfaces])
    if len(faces) > P or len(surfaces) > S:
        raise ValueError(f"environment has {len(faces)} faces / {len(surfaces)} surfaces, pad sizes {P}/{S}")
    obst = np.tile(_padding_plane(), (P, 1))
    omask = np.zeros(P, bool)
    act = np.tile(_padding_plane(), (P, A, 1))
    amask = np.zeros((P, A), bool)
    for j, f in enumerate(faces):
        if len(f.activation) > A:
            raise ValueError(f"face {f.name!r} has {len(f.activation)} activation planes, pad size {A}")
        obst[j] = _plane_np(_unit(f.normal, f"face {f.name!r} normal"), f.point)
        omask[j] = True
        for a, (n, p) in enumerate(f.activation):
            act[j, a] = _plane_np(_unit(n, f"face {f.name!r} activation normal"), p)
            amask[j, a] = True
    surf = np.tile(_padding_plane(), (S, 1))
    smask = np.zeros(S, bool)
    bnd = np.tile(_padding_plane(), (S, V, 1))
    bmask = np.zeros((S, V), bool)
    cent = np.zeros((S, 3))
    mu = np.zeros(S)
    for s, srf in enumerate(surfaces):
        verts = np.asarray(srf.vertices, float)
        if len(verts) > V:
            raise ValueError(f"surface {srf.name!r} has {len(verts)} vertices, pad size {V}")
        n = _unit(srf.normal, f"surface {srf.name!r} normal")
        off = (verts - verts[0]) @ n
        if np.max(np.abs(off)) > 1e-9:
            raise ValueError(f"surface {srf.name!r}: vertices are not coplanar with its normal")
        surf[s] = _plane_np(n, verts[0])
        smask[s] = True
        bn, bp = boundary_planes(Surface(n, verts, srf.friction, srf.name))
        for k in range(len(verts)):
            bnd[s, k] = _plane_np(bn[k], bp[k])
            bmask[s, k] = True
        cent[s] = verts.mean(axis=0)
        mu[s] = srf.friction
        if np.any(np.einsum("kj,kj->k", bn, cent[s] - bp) > 0):
            raise ValueError(f"surface {srf.name!r}: vertices must be convex and counter-clockwise about the normal")
    return Environment(
        obstacles=jnp.asarray(obst),
        obstacle_mask=jnp.asarray(omask),
        activation=jnp.asarray(act),
        activation_mask=jnp.asarray(amask),
        surfaces=jnp.asarray(surf),
        surface_mask=jnp.asarray(smask),
        bounds=jnp.asarray(bnd),
        bounds_mask=jnp.asarray(bmask),
        centroids=jnp.asarray(cent),
        friction=jnp.asarray(mu),
        boxes=jnp.asarray(boxes),
        box_mask=jnp.asarray(box_mask),
        face_of_box=jnp.asarray(np.r_[[f.box is not None for f in faces], np.zeros(P - len(faces), bool)]),
    )


def plane_distance(points, planes):
    """Signed distances ⟨t, n⟩ − d of points (..., 3) to planes (..., 8) (m), broadcasting."""
    return jnp.sum(points * dq.plane_normal(planes), axis=-1) - dq.plane_offset(planes)


def active_obstacles(env: Environment, points):
    """Π_obj(q) per robot point: (..., Npts, P) bool, True where face j applies to point i.

    ``points`` (..., Npts, 3) are the robot's collision points at the current q. A face
    applies when it is real and the point is on the non-positive side of all of the face's
    activation planes (module docs).
    """
    d = plane_distance(points[..., :, None, None, :], env.activation)  # (..., N, P, A)
    behind = (d <= 0.0) | ~env.activation_mask
    return env.obstacle_mask & jnp.all(behind, axis=-1)


def inside_surface(env: Environment, surface, points, tol=0.0):
    """True where points (..., 3) project inside patch ``surface`` (boundary distances ≤ tol)."""
    d = plane_distance(points[..., None, :], env.bounds[surface])
    return jnp.all((d <= tol) | ~env.bounds_mask[surface], axis=-1)


def contact_line(env: Environment, surface):
    """The line l_con (8,) through the patch centroid along its normal (§4.3)."""
    return dq.line(dq.plane_normal(env.surfaces[surface]), env.centroids[surface])
