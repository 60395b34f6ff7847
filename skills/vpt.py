"""View-Point Transformation (thesis section 4.1) and the action-level imitation metrics (section 4.2).

The VPT maps the *allo-centric* image of a demonstrator's arm onto the *ego-centric* image, "as if the system were
observing its own arm". Two versions:

* **3D VPT** (4.1.1), ``I_e = P T Rec(I_a)``: reconstruct the arm posture from one orthographic view (eq. 4.1, the
  [Taylor, 2000] method), find the rigid transformation ``T`` that brings the demonstrator's shoulders and hip onto
  the system's own, and project with the system's own camera ``P``. Here ``T Rec(I_a)`` is :func:`vpt_3d` (points
  in the body frame B below) and ``P`` is the caller's (its own eye; :func:`project_orthographic` is eq. 4.1).
* **2D VPT** (4.1.2, eq. 4.3): an image translation to the shoulder and a mirror (or the identity), :func:`vpt_2d`.

Conventions (metres, pixels, radians; right-handed frames; rotations act on column vectors, ``R @ v``):

* **Image**: ``u`` to the right, ``v`` down, in pixels.
* **Camera** (orthographic, eq. 4.1): ``u = s x``, ``v = s y``; camera coordinates ``x`` right, ``y`` down, ``z``
  along the optical axis away from the camera; ``s`` in pixels per metre. The absolute depth is not observable;
  reconstructions put their first point at depth 0 (the right shoulder for the arm and the torso).
* **Body frame B** of a person (the demonstrator's, and the robot's, defined alike): origin at the **right
  shoulder**, ``x`` forward (out of the chest), ``y`` towards the left shoulder, ``z`` up. The 3D VPT expresses the
  demonstrator's arm in its own B; because the robot's B is defined the same way those coordinates are the ego
  coordinates. A pose ``(R_cam_B, t_cam_B)`` maps B to the camera: ``M_cam = R_cam_B @ M_B + t_cam_B`` (the columns
  of ``R_cam_B`` are B's axes in camera coordinates, ``t_cam_B`` the right shoulder). A person facing the camera
  (the robot across a table) has ``x_B = -z_cam``, ``y_B = +x_cam`` (the left shoulder on the image's right) and
  ``z_B = -y_cam``: :data:`R_FACING`.
* **Depth signs**: ``signs[i] = +1`` when joint ``i + 1`` is farther from the camera than joint ``i``
  (``z_{i+1} - z_i = signs[i] |dz_i|``), ``-1`` when nearer. The thesis' ``dz = z_1 - z_2`` has the opposite
  order; only the magnitude is measured, the sign is the ambiguity that the working volume resolves.

The torso: three points, the right shoulder ``rs``, the left shoulder ``ls`` and the hip ``hip``; ``L3`` is the
shoulder width ``|ls - rs|`` and ``L4`` the torso height, from the shoulders' midpoint to the hip (which lies
straight below the midpoint, so the true torso is ``rs = 0``, ``ls = (0, L3, 0)``, ``hip = (0, L3/2, -L4)`` in B).

Known limits (orthography, not this code): the out-of-plane angles of the torso come with a sign ambiguity (a turn
by +30 deg and by -30 deg foreshorten the shoulders alike; the thesis' arccos drops the sign too), see
:func:`vpt_3d` for how it is chosen; and eq. 4.1 is ill-conditioned for a link nearly parallel to the image plane
(``|dz| ~ sqrt(2 L dl / s)`` for an image-length error ``dl``: 1 px at 300 px/m on a 0.3 m link is 4.5 cm).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["IN_FRONT", "R_FACING", "PinholeCamera", "reconstruct_chain_pinhole", "torso_depth",
           "Vpt3DResult", "WorkingVolume", "body_frame", "choose_signs", "front_cost",
           "imitation_metric", "link_depth", "link_ratios", "project_orthographic", "reconstruct_chain",
           "reconstruct_torso", "retarget", "scale_lower_bound", "thesis_angles", "to_body", "vpt_2d", "vpt_3d"]

#: ``R_cam_B`` of a person facing the camera upright (body x towards the camera, up = image up).
R_FACING = np.array([[0.0, 1.0, 0.0],
                     [0.0, 0.0, -1.0],
                     [-1.0, 0.0, 0.0]])

_EPS = 1e-12


# --------------------------------------------------------------------------------------------------------------
# Orthographic camera and eq. 4.1 / 4.2
# --------------------------------------------------------------------------------------------------------------


def project_orthographic(M: np.ndarray, s: float) -> np.ndarray:
    """Eq. 4.1: ``m = s [I_2 0] M``. ``M`` (..., 3) camera coordinates [m] -> (..., 2) image ``(u, v)`` [px].

    ``s`` in px/m. The caller brings its own camera: express the points in that camera's frame first.
    """
    M = np.asarray(M, dtype=np.float64)
    if M.shape[-1] != 3:
        raise ValueError(f"points must have 3 coordinates, got shape {M.shape}")
    return float(s) * M[..., :2]


def scale_lower_bound(l_img: np.ndarray, L: np.ndarray) -> float:
    """Eq. 4.2: the smallest admissible scale ``s >= max_i l_i / L_i`` [px/m].

    ``l_img`` (K,): the links' image lengths [px]; ``L`` (K,): their true lengths [m], > 0 (the thesis' four: upper
    arm, forearm, shoulder width, torso height). The bound equals the true ``s`` when one of the links is
    fronto-parallel and is below it otherwise; a smaller ``s`` makes some link longer than its true length.
    """
    l_img = np.asarray(l_img, dtype=np.float64).ravel()
    L = np.asarray(L, dtype=np.float64).ravel()
    if l_img.shape != L.shape or l_img.size == 0:
        raise ValueError(f"need as many image lengths as link lengths (>= 1), got {l_img.shape} and {L.shape}")
    if np.any(L <= 0.0) or np.any(l_img < 0.0):
        raise ValueError("link lengths must be positive and image lengths non-negative")
    return float(np.max(l_img / L))


def link_depth(l_img: float | np.ndarray, L: float | np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 4.1: a link's depth difference ``|dz| = sqrt(L^2 - l^2 / s^2)`` [m], with its residual [m].

    ``l_img`` (the thesis' ``l``): image length [px]; ``L``: true length [m]; ``s`` [px/m]; ``l_img`` and ``L``
    broadcast. When ``l / s > L`` (image noise, or an ``s`` below the eq. 4.2 bound) ``|dz|`` is clipped at 0 and the
    residual is the excess ``l / s - L`` (0 otherwise). Returns float arrays of the broadcast shape (0-d for
    scalars).
    """
    if s <= 0.0:
        raise ValueError(f"scale must be positive, got {s}")
    L = np.asarray(L, dtype=np.float64)
    proj = np.asarray(l_img, dtype=np.float64) / float(s)
    dz = np.sqrt(np.clip(L * L - proj * proj, 0.0, None))
    residual = np.clip(proj - L, 0.0, None)
    return dz, residual


def _check_signs(signs: np.ndarray | tuple[int, ...], n: int) -> np.ndarray:
    sg = np.asarray(signs, dtype=np.float64).ravel()
    if sg.shape != (n,) or not np.all(np.abs(sg) == 1.0):
        raise ValueError(f"need {n} signs, each +1 or -1, got {signs!r}")
    return sg


def reconstruct_chain(m: np.ndarray, L: np.ndarray, s: float, signs: np.ndarray | tuple[int, ...],
                      *, z0: float = 0.0) -> np.ndarray:
    """Rec of 4.1.1: the 3D chain from its image, eq. 4.1 link by link. Returns (N, 3) camera coordinates [m].

    ``m`` (N, 2): the joints' image points [px], from the root (the shoulder) out; ``L`` (N-1,): the link
    lengths [m]; ``s`` [px/m]; ``signs`` (N-1,) of +-1 (module docstring: +1 = the next joint is farther).
    ``x = u/s``, ``y = v/s``, ``z_0 = z0`` (default 0: the thesis leaves the absolute depth free) and
    ``z_{i+1} = z_i + signs[i] |dz_i|``; a link seen longer than ``s L`` gets ``dz = 0`` (see :func:`link_depth`).
    """
    m = np.asarray(m, dtype=np.float64)
    L = np.asarray(L, dtype=np.float64).ravel()
    if m.ndim != 2 or m.shape[1] != 2 or m.shape[0] < 2 or L.shape != (m.shape[0] - 1,):
        raise ValueError(f"need (N, 2) image points, N >= 2, and N-1 lengths; got {m.shape} and {L.shape}")
    sg = _check_signs(signs, L.size)
    dz, _ = link_depth(np.linalg.norm(np.diff(m, axis=0), axis=1), L, s)
    out = np.empty((m.shape[0], 3))
    out[:, :2] = m / float(s)
    out[:, 2] = float(z0) + np.concatenate(([0.0], np.cumsum(sg * dz)))
    return out


def reconstruct_torso(m_rs: np.ndarray, m_ls: np.ndarray, m_hip: np.ndarray, L3: float, L4: float, s: float,
                      signs: np.ndarray | tuple[int, int]) -> np.ndarray:
    """The torso's three points in camera coordinates [m]: (3, 3), rows right shoulder, left shoulder, hip.

    Image points (2,) [px]; ``L3`` the shoulder width and ``L4`` the torso height (shoulders' midpoint to hip) [m];
    ``signs`` (2,): the depth signs of ``ls - rs`` and of ``hip - midpoint`` (+1 = farther from the camera). The
    right shoulder is at depth 0; depth differences by eq. 4.1, clipped at 0 like :func:`link_depth`.
    """
    m_rs, m_ls, m_hip = (np.asarray(p, dtype=np.float64).reshape(2) for p in (m_rs, m_ls, m_hip))
    sg = _check_signs(signs, 2)
    m_mid = 0.5 * (m_rs + m_ls)
    (dz_ls, dz_hip), _ = link_depth(np.array([np.linalg.norm(m_ls - m_rs), np.linalg.norm(m_hip - m_mid)]),
                                    np.array([L3, L4]), s)
    z_ls = sg[0] * dz_ls
    z_hip = 0.5 * z_ls + sg[1] * dz_hip
    out = np.empty((3, 3))
    out[:, :2] = np.stack([m_rs, m_ls, m_hip]) / float(s)
    out[:, 2] = [0.0, z_ls, z_hip]
    return out


# --------------------------------------------------------------------------------------------------------------
# The rigid transformation T
# --------------------------------------------------------------------------------------------------------------


def body_frame(M_rs: np.ndarray, M_ls: np.ndarray, M_hip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T of 4.1.1: the body frame B from the shoulders and the hip, as ``(R_cam_B (3, 3), t_cam_B (3,))``.

    Points (3,) in camera coordinates [m]. The origin is the right shoulder (the thesis' ``t = -m_rs`` in the image),
    the axes align the shoulder line and the shoulder-hip contour: ``y = (M_ls - M_rs) / |.|``, ``z`` = the
    component of ``(M_rs + M_ls)/2 - M_hip`` orthogonal to ``y``, normalised, ``x = y cross z``. ``M_B = R^T (M_cam -
    t)`` (:func:`to_body`). Raises ValueError for coincident shoulders or a hip on the shoulder line.
    """
    M_rs, M_ls, M_hip = (np.asarray(p, dtype=np.float64).reshape(3) for p in (M_rs, M_ls, M_hip))
    y = M_ls - M_rs
    ny = np.linalg.norm(y)
    if ny < _EPS:
        raise ValueError("the shoulders coincide")
    y = y / ny
    d = 0.5 * (M_rs + M_ls) - M_hip
    z = d - (d @ y) * y
    nz = np.linalg.norm(z)
    if nz < _EPS * max(1.0, float(np.linalg.norm(d))):
        raise ValueError("the hip lies on the shoulder line")
    z = z / nz
    x = np.cross(y, z)
    return np.column_stack([x, y, z]), M_rs.copy()


def to_body(M_cam: np.ndarray, R_cam_B: np.ndarray, t_cam_B: np.ndarray) -> np.ndarray:
    """Points (..., 3) from camera coordinates to B: ``M_B = R_cam_B^T (M_cam - t_cam_B)`` [m]."""
    M = np.asarray(M_cam, dtype=np.float64)
    return (M - np.asarray(t_cam_B, dtype=np.float64)) @ np.asarray(R_cam_B, dtype=np.float64)


def thesis_angles(m_rs: np.ndarray, m_ls: np.ndarray, m_hip: np.ndarray, L3: float, L4: float,
                  s: float) -> tuple[float, float, float]:
    """The angles ``(phi, theta, psi)`` [rad] of 4.1.1, read from the torso's image as the thesis intends.

    * ``phi = atan2(v_ls - v_rs, u_ls - u_rs)``: the image rotation of the shoulder line (about the optical axis;
      positive turns the left shoulder down in the image). In (-pi, pi]; 0 for an upright person facing the camera.
    * ``theta`` in [0, pi/2]: the turn about the vertical, from the shoulders' foreshortening,
      ``cos theta = |m_ls - m_rs| / (s L3)``.
    * ``psi`` in [0, pi/2]: the tilt (leaning forward or back), from the torso's foreshortening,
      ``cos psi = |m_hip - m_mid| / (s L4)`` with ``m_mid`` the shoulders' image midpoint.

    Ratios above 1 (noise, too small ``s``) are clipped to 1. The printed formulas, ``theta = arccos(u_hip / L4)``
    and ``psi = arccos(v_hip / L3)``, are garbled: they divide pixels by metres (no ``s``), pair the hip's ``u``
    with the torso height and its ``v`` with the shoulder width, and do not vanish for an upright person facing the
    camera. The thesis' next sentence, "a 3D rotation can be estimated from the proportions between shoulder width
    and ... height", is the foreshortening reading used here. Each angle is that of its body line (shoulder line,
    torso line) with the image plane, i.e. ``sin theta = |R_cam_B[2, 1]|`` and ``sin psi = |R_cam_B[2, 2]|`` for the
    rotation of :func:`body_frame`. Their signs are not observable under orthography (the arccos drops them). The
    two are not an Euler triple: for ``R_cam_B = Rz(phi) Ry(a) Rx(b) R_FACING`` (camera axes) ``theta = |a|`` but
    ``sin psi = |sin b cos a|``; for a pure turn or a pure tilt they are exact.
    """
    m_rs, m_ls, m_hip = (np.asarray(p, dtype=np.float64).reshape(2) for p in (m_rs, m_ls, m_hip))
    if s <= 0.0 or L3 <= 0.0 or L4 <= 0.0:
        raise ValueError("s, L3 and L4 must be positive")
    sh = m_ls - m_rs
    phi = math.atan2(float(sh[1]), float(sh[0]))
    c_theta = min(1.0, float(np.linalg.norm(sh)) / (s * L3))
    c_psi = min(1.0, float(np.linalg.norm(m_hip - 0.5 * (m_rs + m_ls))) / (s * L4))
    return phi, math.acos(c_theta), math.acos(c_psi)


# --------------------------------------------------------------------------------------------------------------
# Resolving the depth signs: the working volume
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorkingVolume:
    """An axis-aligned box in B [m] that every point of the arm must lie in (bounds inclusive; +-inf allowed).

    The thesis resolves eq. 4.1's sign ambiguity "by restricting the working volume of the arm". The default box is
    the half-space in front of the torso plane, ``x_B >= -0.05`` (:data:`IN_FRONT`); the shoulder (B's origin) must
    be inside the box. Call it on (N, 3) B-frame points: True when all are inside.
    """

    lo: tuple[float, float, float] = (-0.05, -math.inf, -math.inf)
    hi: tuple[float, float, float] = (math.inf, math.inf, math.inf)

    def __post_init__(self) -> None:
        if len(self.lo) != 3 or len(self.hi) != 3 or any(a > b for a, b in zip(self.lo, self.hi, strict=True)):
            raise ValueError(f"need 3 lower bounds <= 3 upper bounds, got {self.lo} and {self.hi}")

    def __call__(self, M_B: np.ndarray) -> bool:
        M = np.asarray(M_B, dtype=np.float64).reshape(-1, 3)
        return bool(np.all(M >= np.asarray(self.lo)) and np.all(M <= np.asarray(self.hi)))


#: The arm in front of the torso plane (5 cm of slack).
IN_FRONT = WorkingVolume()


def front_cost(M_B: np.ndarray) -> float:
    """The default tie-break among admissible sign choices: ``-sum_i x_B,i`` (prefer the arm farthest in front).

    The arm works in front of the body (towards the table and the robot); when several sign choices fit the working
    volume, the one that reaches farthest forward is taken. A choice, not the thesis': pass your own ``cost``.
    """
    return -float(np.sum(np.asarray(M_B, dtype=np.float64)[..., 0]))


@dataclass(frozen=True)
class PinholeCamera:
    """The robot's own eye as a pinhole: focal length ``f`` [px], principal point ``(cx, cy)`` [px]. Camera
    coordinates as the module's (x right, y down, z forward, metres); pixel ``(u, v)`` is the ray
    ``((u - cx) / f, (v - cy) / f, 1)``."""

    f: float
    cx: float
    cy: float

    def ray(self, m: np.ndarray) -> np.ndarray:
        m = np.asarray(m, dtype=np.float64)
        return np.stack([(m[..., 0] - self.cx) / self.f, (m[..., 1] - self.cy) / self.f, np.ones(m.shape[:-1])], -1)

    def project(self, M: np.ndarray) -> np.ndarray:
        M = np.asarray(M, dtype=np.float64)
        return np.stack([self.cx + self.f * M[..., 0] / M[..., 2], self.cy + self.f * M[..., 1] / M[..., 2]], -1)


def _on_ray(r: np.ndarray, P: np.ndarray, L: float) -> tuple[tuple[float, ...], float]:
    """Depths ``lam`` along ray ``r`` of the points ``L`` from ``P`` (eq. 4.1 for a pinhole: ``|lam r - P| = L``),
    nearer first; one root (the ray's closest point to ``P``) and the shortfall when the ray passes farther than
    ``L`` from ``P``."""
    a, b, c = float(r @ r), float(r @ P), float(P @ P) - L * L
    disc = b * b - a * c
    if disc <= 0.0:
        lam = b / a
        return (lam,), float(np.linalg.norm(lam * r - P) - L)
    root = math.sqrt(disc)
    return ((b - root) / a, (b + root) / a), 0.0


def reconstruct_chain_pinhole(m: np.ndarray, L: np.ndarray, P0: np.ndarray, signs: tuple[int, ...],
                              camera: PinholeCamera) -> tuple[np.ndarray, float] | None:
    """The chain of image joints ``m`` (N, 2) [px] with links ``L`` (N-1,) [m] under the pinhole ``camera``, its
    first joint at ``P0`` (3,): each next joint on its pixel's ray at ``L_i`` from the last (the perspective form of
    eq. 4.1), ``signs[i] = +1`` the farther root, ``-1`` the nearer. Returns ``((N, 3), shortfall [m])``, or None for
    a sign asked of a link with one root only (its ray is at least ``L_i`` away: it lies in the image plane)."""
    rays = camera.ray(np.asarray(m, dtype=np.float64))
    pts, short = [np.asarray(P0, dtype=np.float64)], 0.0
    for i, Li in enumerate(np.asarray(L, dtype=np.float64).ravel()):
        roots, gap = _on_ray(rays[i + 1], pts[-1], float(Li))
        if len(roots) == 1 and signs[i] != 1:
            return None
        pts.append(roots[-1 if signs[i] > 0 else 0] * rays[i + 1])
        short += max(gap, 0.0)
    return np.array(pts), short


def _sign_choices(dz: np.ndarray) -> list[tuple[int, ...]]:
    # a link with no depth has one choice, not two identical ones
    return list(itertools.product(*[(1, -1) if d > _EPS else (1,) for d in dz]))


def _arm_candidates(m_arm: np.ndarray, L: np.ndarray, s: float, R: np.ndarray, t: np.ndarray,
                    in_volume: Callable[[np.ndarray], bool],
                    z0: float) -> list[tuple[tuple[int, ...], np.ndarray, np.ndarray]]:
    m_arm = np.asarray(m_arm, dtype=np.float64)
    L = np.asarray(L, dtype=np.float64).ravel()
    if m_arm.ndim != 2 or m_arm.shape[1] != 2 or L.shape != (m_arm.shape[0] - 1,):
        raise ValueError(f"need (N, 2) image points and N-1 lengths, got {m_arm.shape} and {L.shape}")
    dz, _ = link_depth(np.linalg.norm(np.diff(m_arm, axis=0), axis=1), L, s)
    out = []
    for signs in _sign_choices(dz):
        M_cam = reconstruct_chain(m_arm, L, s, signs, z0=z0)
        M_B = to_body(M_cam, R, t)
        if in_volume(M_B):
            out.append((signs, M_cam, M_B))
    return out


def _arm_candidates_pinhole(m_arm: np.ndarray, L: np.ndarray, P0: np.ndarray, camera: PinholeCamera,
                            R: np.ndarray, t: np.ndarray, in_volume: Callable[[np.ndarray], bool],
                            ) -> list[tuple[tuple[int, ...], np.ndarray, np.ndarray]]:
    out = []
    for signs in itertools.product((1, -1), repeat=len(L)):
        rec = reconstruct_chain_pinhole(m_arm, L, P0, signs, camera)
        if rec is None:
            continue
        M_B = to_body(rec[0], R, t)
        if in_volume(M_B):
            out.append((tuple(int(x) for x in signs), rec[0], M_B))
    return out


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64), axis=-1)))


def choose_signs(m_arm: np.ndarray, L: np.ndarray, s: float, R_cam_B: np.ndarray, t_cam_B: np.ndarray,
                 in_volume: Callable[[np.ndarray], bool] = IN_FRONT, previous: np.ndarray | None = None, *,
                 cost: Callable[[np.ndarray], float] = front_cost,
                 z0: float = 0.0) -> tuple[tuple[int, ...], np.ndarray] | None:
    """Resolve eq. 4.1's depth signs of an arm chain by its working volume; ``(signs, M_B (N, 3))`` or None.

    ``m_arm`` (N, 2) [px], root (the right shoulder) first; ``L`` (N-1,) [m]; ``s`` [px/m]; ``(R_cam_B, t_cam_B)``
    the body frame (:func:`body_frame`). Enumerates the ``2^(N-1)`` sign choices (one for a link with no depth),
    reconstructs each (:func:`reconstruct_chain`, root at depth ``z0``), maps it to B and keeps those for which
    ``in_volume(M_B)`` holds (a callable on (N, 3) B points, e.g. a :class:`WorkingVolume`). Among those it takes
    the one closest to ``previous`` ((N, 3) in B, the last frame's posture: the sum of the joints' distances,
    temporal continuity), otherwise the one with the smallest ``cost(M_B)`` (:func:`front_cost` by default). None
    when no choice fits: no guessing. ``signs`` is a tuple of +-1 (module docstring).
    """
    cands = _arm_candidates(m_arm, L, s, R_cam_B, t_cam_B, in_volume, z0)
    if not cands:
        return None

    def key(c: tuple[tuple[int, ...], np.ndarray, np.ndarray]) -> tuple[float, ...]:
        return (cost(c[2]),) if previous is None else (_distance(c[2], previous), cost(c[2]))

    signs, _, M_B = min(cands, key=key)
    return signs, M_B


# --------------------------------------------------------------------------------------------------------------
# Bodies of different sizes
# --------------------------------------------------------------------------------------------------------------


def link_ratios(L_demo: np.ndarray, L_robot: np.ndarray) -> np.ndarray:
    """Per-link ratios ``L_robot / L_demo`` (K,): the factor from the demonstrator's lengths to the robot's."""
    L_demo = np.asarray(L_demo, dtype=np.float64).ravel()
    L_robot = np.asarray(L_robot, dtype=np.float64).ravel()
    if L_demo.shape != L_robot.shape or np.any(L_demo <= 0.0) or np.any(L_robot <= 0.0):
        raise ValueError(f"need positive lengths of one shape, got {L_demo.shape} and {L_robot.shape}")
    return L_robot / L_demo


def retarget(M_B: np.ndarray, L_robot: np.ndarray) -> np.ndarray:
    """The demonstrator's posture on the robot's body: (N, 3) B points [m] -> (N, 3) with the robot's lengths.

    Every link keeps its direction and gets the robot's length ``L_robot`` (N-1,); the chain starts at the
    robot's shoulder, B's origin. (The demonstrator may be taller with longer limbs: the posture, not the hand's
    position, is what carries over.) Raises ValueError for a link of zero length (no direction).
    """
    M = np.asarray(M_B, dtype=np.float64)
    L = np.asarray(L_robot, dtype=np.float64).ravel()
    if M.ndim != 2 or M.shape[1] != 3 or L.shape != (M.shape[0] - 1,):
        raise ValueError(f"need (N, 3) points and N-1 lengths, got {M.shape} and {L.shape}")
    d = np.diff(M, axis=0)
    n = np.linalg.norm(d, axis=1)
    if np.any(n < _EPS):
        raise ValueError("a link of zero length has no direction")
    return np.vstack([np.zeros(3), np.cumsum(d / n[:, None] * L[:, None], axis=0)])


# --------------------------------------------------------------------------------------------------------------
# The 3D VPT
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Vpt3DResult:
    """The outcome of :func:`vpt_3d`. Arrays in metres; camera coordinates with the right shoulder at depth 0.

    ``points_B`` is ``T Rec(I_a)`` with the demonstrator's lengths, ``points_robot`` the same posture with the
    robot's (:func:`retarget`); project either with the robot's own camera to get the ego image.
    """

    s: float  #: scale used [px/m]
    signs: tuple[int, ...]  #: the arm's depth signs (N-1,)
    torso_signs: tuple[int, int]  #: depth signs of ls - rs and of hip - shoulders' midpoint
    R_cam_B: np.ndarray = field(repr=False)  #: (3, 3)
    t_cam_B: np.ndarray = field(repr=False)  #: (3,) the right shoulder
    torso_cam: np.ndarray = field(repr=False)  #: (3, 3) rows rs, ls, hip
    points_cam: np.ndarray = field(repr=False)  #: (N, 3) the arm
    points_B: np.ndarray = field(repr=False)  #: (N, 3) the arm in B, demonstrator's lengths
    points_robot: np.ndarray = field(repr=False)  #: (N, 3) the arm in B, robot's lengths
    residual: float = 0.0  #: total eq. 4.1 clipping excess over the arm and torso links [m]
    n_candidates: int = 1  #: how many (torso, arm) sign choices were admissible (1 = unambiguous)


def _horizontal_torsos(options: list[tuple[int, np.ndarray]], P_rs: np.ndarray, L3: float, L4: float,
                       z: np.ndarray) -> list[tuple[tuple[int, int], np.ndarray]]:
    """Of the candidate shoulder lines ``(sign, y)`` from the right shoulder ``P_rs``, those within 0.05 (cosine
    with the vertical ``z``) of the most horizontal, each made horizontal: the torso rows rs, ls, hip."""
    if not options:
        return []
    errs = [abs(float(y @ z)) / max(np.linalg.norm(y), _EPS) for _, y in options]
    out = []
    for err, (sg, y) in zip(errs, options, strict=True):
        if err > min(errs) + 0.05:
            continue
        y = y - (y @ z) * z
        y /= max(np.linalg.norm(y), _EPS)
        out.append(((sg, 1), np.array([P_rs, P_rs + L3 * y, P_rs + 0.5 * L3 * y - L4 * z])))
    return out


def _upright_torsos(m_rs: np.ndarray, m_ls: np.ndarray, L3: float, L4: float, s: float, up_cam: np.ndarray,
                    torso_signs: tuple[int, int] | None) -> list[tuple[tuple[int, int], np.ndarray]]:
    """The torso of an upright person (rows rs, ls, hip in camera coordinates): the shoulder line's depth by eq.
    4.1 with either sign (``torso_signs[0]`` imposes one), made horizontal (orthogonal to ``up_cam``), the hip
    ``L4`` straight below the shoulders' midpoint. Both signs are kept unless one makes the shoulder line clearly
    less horizontal (by more than 0.05 in the cosine with the vertical): the template's shoulders lie on one
    image row, so the turn's sign is mostly the caller's (``previous``, ``cost``)."""
    z = up_cam / np.linalg.norm(up_cam)
    d_px = np.asarray(m_ls, np.float64) - np.asarray(m_rs, np.float64)
    dz, _ = link_depth(float(np.hypot(*d_px)), L3, s)
    d = d_px / s
    t = np.array([m_rs[0] / s, m_rs[1] / s, 0.0])
    options = [(int(sg), np.array([d[0], d[1], sg * float(dz)]))
               for sg in ((torso_signs[0],) if torso_signs is not None else ((1, -1) if dz > _EPS else (1,)))]
    return _horizontal_torsos(options, t, L3, L4, z)


def torso_depth(m_rs: np.ndarray, m_ls: np.ndarray, m_hip: np.ndarray, L4: float, up_cam: np.ndarray,
                camera: PinholeCamera) -> float | None:
    """The shoulders' depth [m] from the torso's image height under the pinhole: the hip ``L4`` straight below
    the shoulders' midpoint (an upright person), whose midpoint is at depth ``Z`` on the mean of the two shoulders'
    rays, must project onto ``m_hip``'s row: ``v_hip - cy = f (Z a_y - L4 up_y) / (Z a_z - L4 up_z)``, linear in
    ``Z``. The shoulder line's own length is not used: the turn shortens it. None when the rows give no depth."""
    a = 0.5 * (camera.ray(np.asarray(m_rs, np.float64)) + camera.ray(np.asarray(m_ls, np.float64)))
    z = up_cam / np.linalg.norm(up_cam)
    dv = float(np.asarray(m_hip, np.float64)[1]) - camera.cy
    den = dv * a[2] - camera.f * a[1]
    if abs(den) < _EPS:
        return None
    return float(L4 * (dv * z[2] - camera.f * z[1]) / den)


def _upright_torsos_pinhole(m_rs: np.ndarray, m_ls: np.ndarray, L3: float, L4: float, P_rs: np.ndarray,
                            up_cam: np.ndarray, camera: PinholeCamera,
                            torso_signs: tuple[int, int] | None) -> list[tuple[tuple[int, int], np.ndarray]]:
    """:func:`_upright_torsos` for the pinhole: the left shoulder on its ray ``L3`` from ``P_rs``."""
    z = up_cam / np.linalg.norm(up_cam)
    roots, _ = _on_ray(camera.ray(np.asarray(m_ls, np.float64)), P_rs, L3)
    options = []
    for k, lam in enumerate(roots):
        sg = 1 if (len(roots) == 1 or k == 1) else -1
        if torso_signs is not None and len(roots) == 2 and sg != torso_signs[0]:
            continue
        options.append((sg, lam * camera.ray(np.asarray(m_ls, np.float64)) - P_rs))
    return _horizontal_torsos(options, P_rs, L3, L4, z)


def vpt_3d(m_arm: np.ndarray, m_rs: np.ndarray, m_ls: np.ndarray, m_hip: np.ndarray, L_demo: np.ndarray, L3: float,
           L4: float, L_robot: np.ndarray, s: float | None = None,
           in_volume: Callable[[np.ndarray], bool] = IN_FRONT, previous: Vpt3DResult | np.ndarray | None = None,
           *, torso_signs: tuple[int, int] | None = None,
           cost: Callable[[np.ndarray], float] = front_cost, up_cam: np.ndarray | None = None,
           camera: PinholeCamera | None = None, prior_weight: float = 0.0) -> Vpt3DResult | None:
    """The 3D VPT of 4.1.1, ``T Rec(I_a)``: the demonstrator's arm posture in B, also on the robot's lengths.

    Inputs: ``m_arm`` (N, 2) [px] the arm's image joints, the right shoulder first (the same image point as
    ``m_rs``; both get depth 0); ``m_rs``, ``m_ls``, ``m_hip`` (2,) [px]; ``L_demo`` (N-1,) the demonstrator's arm
    links, ``L3`` its shoulder width and ``L4`` its torso height [m]; ``L_robot`` (N-1,) the robot's arm links [m].

    1. Scale: ``s`` [px/m] (a template, eq. 4.1) or, when None, the eq. 4.2 bound over the arm links, the shoulder
       width and the torso height (exact when one of them is fronto-parallel, too small otherwise: the
       reconstruction then stretches in depth).
    2. Torso (:func:`reconstruct_torso`) for each of its (up to) four depth-sign choices, keeping those whose body
       frame (:func:`body_frame`) faces the camera, ``x_B . z_cam < 0``; ``torso_signs`` imposes one choice.
    3. Arm signs for each kept torso (:func:`choose_signs`' candidates: inside ``in_volume``).
    4. Among all admissible (torso, arm) pairs: the one closest to ``previous`` (a :class:`Vpt3DResult`: sum of
       distances of the arm's B points and of the torso's camera points; an (N, 3) array: the arm's B points),
       otherwise the smallest ``cost`` of the arm's B points (:func:`front_cost`: farthest in front).
    5. :func:`retarget` onto ``L_robot``.

    How the torso's signs get fixed. The facing test (the person faces the camera) is in effect decided by the
    image, ``x_cam(x_B) = y_x z_y - y_y z_x`` from the image components of the frame's y and z: it rejects a person
    seen from behind (the left shoulder on the image's left), not a sign choice. The working volume rejects the
    whole-scene depth reflection (every sign flipped), which keeps the image and the facing but puts an arm that is
    in front of the body behind it. What nothing here can see is the sign of the turn about the vertical (and of
    the tilt): a person turned by +a and one turned by -a project the same torso (orthography; the arccos of
    :func:`thesis_angles`). Without ``previous`` or ``torso_signs`` that choice falls to ``cost``, a preference,
    not a measurement, and it can pick the mirror turn (with the arm then rotated about the vertical in B); give
    the previous frame's result (continuity) or ``torso_signs`` when the turn's direction matters.
    ``n_candidates`` tells whether there was a choice to make. Returns None when nothing fits the volume (or the
    person faces away).

    ``up_cam`` (3,): the world's vertical in camera coordinates, which the robot knows from its own head angles
    (proprioception). Given it, the demonstrator is taken to sit upright: ``z_B = up_cam``, the shoulder line is
    the horizontal direction through the two shoulders' image points (its depth sign, the turn's, from
    :func:`_upright_torsos`), and the hip only enters the scale bound. This removes the torso's tilt from the
    reconstruction, whose sign orthography cannot see either: with the eyes looking down at the demonstrator by
    12 deg (the gestures scene) a wrong tilt rotates the arm by 24 deg about the shoulder line, 20 cm at the hand.

    ``camera`` (with ``up_cam``): reconstruct under the robot's own pinhole eye instead of orthography, the right
    shoulder at the depth ``f / s`` the template's scale gives, every next joint on its pixel's ray at its link's
    length from the last (:func:`reconstruct_chain_pinhole`). At 2 m an arm reaching 0.3 m towards the eye changes
    its image scale by 15 %, which orthography reads as foreshortening: measured on the gestures scene with exact
    image points, orthography is 15 cm off at the elbow of an arm hanging below the shoulder, the pinhole 0.
    ``points_cam`` are then metric camera coordinates.

    ``prior_weight``: with ``previous``, the choice minimises the distance to it plus ``prior_weight`` times
    ``cost`` (e.g. the distance to a rest posture): where the two depth branches of a link meet (the link crosses
    the image plane) continuity alone cannot tell which one the arm leaves on, and the prior decides.
    """
    m_arm = np.asarray(m_arm, dtype=np.float64)
    m_rs, m_ls, m_hip = (np.asarray(p, dtype=np.float64).reshape(2) for p in (m_rs, m_ls, m_hip))
    L_demo = np.asarray(L_demo, dtype=np.float64).ravel()
    if m_arm.ndim != 2 or m_arm.shape[1] != 2 or L_demo.shape != (m_arm.shape[0] - 1,):
        raise ValueError(f"need (N, 2) arm image points and N-1 lengths, got {m_arm.shape} and {L_demo.shape}")
    l_arm = np.linalg.norm(np.diff(m_arm, axis=0), axis=1)
    l_torso = np.array([np.linalg.norm(m_ls - m_rs), np.linalg.norm(m_hip - 0.5 * (m_rs + m_ls))])
    L_torso = np.array([L3, L4], dtype=np.float64)
    if s is None:
        s = scale_lower_bound(np.concatenate([l_arm, l_torso]), np.concatenate([L_demo, L_torso]))
    s = float(s)
    _, res_arm = link_depth(l_arm, L_demo, s)
    dz_torso, res_torso = link_depth(l_torso, L_torso, s)
    residual = float(np.sum(res_arm) + np.sum(res_torso))

    P_rs = None
    if camera is not None:
        if up_cam is None:
            raise ValueError("the pinhole reconstruction needs up_cam (the demonstrator is taken to sit upright)")
        Z0 = torso_depth(m_rs, m_ls, m_hip, L4, np.asarray(up_cam, np.float64), camera)
        if Z0 is None or not (0.0 < Z0 < 1e3):
            Z0 = camera.f / s
        P_rs = Z0 * camera.ray(m_rs)
        torsos = _upright_torsos_pinhole(m_rs, m_ls, L3, L4, P_rs, np.asarray(up_cam, np.float64), camera,
                                         torso_signs)
    elif up_cam is not None:
        torsos = _upright_torsos(m_rs, m_ls, L3, L4, s, np.asarray(up_cam, np.float64), torso_signs)
    else:
        torso_choices = [tuple(torso_signs)] if torso_signs is not None else _sign_choices(dz_torso)
        torsos = [(ts, reconstruct_torso(m_rs, m_ls, m_hip, L3, L4, s, ts)) for ts in torso_choices]
    cands = []
    for ts, torso in torsos:
        R, t = body_frame(*torso)
        if R[2, 0] >= 0.0:  # looks away from the camera
            continue
        arms = (_arm_candidates(m_arm, L_demo, s, R, t, in_volume, 0.0) if P_rs is None else
                _arm_candidates_pinhole(m_arm, L_demo, P_rs, camera, R, t, in_volume))
        for signs, M_cam, M_B in arms:
            cands.append(((int(ts[0]), int(ts[1])), torso, R, t, signs, M_cam, M_B))
    if not cands:
        return None

    def key(c: tuple) -> tuple[float, ...]:
        if previous is None:
            return (cost(c[6]),)
        if isinstance(previous, Vpt3DResult):
            d = _distance(c[6], previous.points_B) + _distance(c[1] - c[1][0], previous.torso_cam
                                                               - previous.torso_cam[0])
        else:
            d = _distance(c[6], previous)
        return (d + prior_weight * cost(c[6]), cost(c[6]))

    ts, torso, R, t, signs, M_cam, M_B = min(cands, key=key)
    return Vpt3DResult(s=s, signs=tuple(int(x) for x in signs), torso_signs=ts, R_cam_B=R, t_cam_B=t,
                       torso_cam=torso, points_cam=M_cam, points_B=M_B, points_robot=retarget(M_B, L_robot),
                       residual=residual, n_candidates=len(cands))


# --------------------------------------------------------------------------------------------------------------
# The 2D VPT and the metrics
# --------------------------------------------------------------------------------------------------------------


def vpt_2d(m: np.ndarray, m_shoulder: np.ndarray, mirror: bool = True, scale: float = 1.0) -> np.ndarray:
    """Eq. 4.3: ``VPT(m) = scale * D (m - m_s)``, ``D = diag(-1, 1)`` (``mirror``) or the identity. (..., 2) [px].

    ``m`` (..., 2): the demonstrator's image points (hand, elbow) [px]; ``m_shoulder`` (2,): its shoulder, which the
    VPT brings to the image origin (the system's own shoulder, by definition). The mirror flips ``u`` only. The
    thesis: with ``D = diag(-1, 1)`` and the same arm as the demonstrator's, the imitation is a mirror image of the
    original; with the identity it is "correct". ``scale`` (e.g. a :func:`link_ratios` value) maps between bodies
    of different sizes. The 2D VPT treats the movement as fronto-parallel: depth is not imitated.
    """
    m = np.asarray(m, dtype=np.float64)
    ms = np.asarray(m_shoulder, dtype=np.float64).reshape(2)
    if m.shape[-1] != 2:
        raise ValueError(f"image points must have 2 coordinates, got shape {m.shape}")
    d = np.array([-1.0, 1.0]) if mirror else np.ones(2)
    return float(scale) * d * (m - ms)


def imitation_metric(allo_vpt: np.ndarray, ego: np.ndarray, dt: float) -> float:
    """``im_3D`` / ``im_2D`` of 4.2: ``int sum_k |VPT(I_a)_k(t) - I_e,k(t)| dt`` (trapezoid rule).

    ``allo_vpt`` (T, K, D): the VPT'd allo-image's K points (hand, elbow, ...) at T samples, ``dt`` [s] apart;
    ``ego`` (T, K, D): the ego-image's (D = 2 for image points [px], 3 for B points [m]); (T, D) is taken as K = 1.
    The thesis writes the integral of the difference itself; a signed difference would cancel, so this takes the
    Euclidean norm per point and sums over the points (units: px s or m s). 0 for T < 2.
    """
    a = np.asarray(allo_vpt, dtype=np.float64)
    e = np.asarray(ego, dtype=np.float64)
    if a.shape != e.shape or a.ndim not in (2, 3):
        raise ValueError(f"need two (T, K, D) or (T, D) arrays of one shape, got {a.shape} and {e.shape}")
    if dt <= 0.0:
        raise ValueError(f"dt must be positive, got {dt}")
    if a.ndim == 2:
        a, e = a[:, None, :], e[:, None, :]
    per_t = np.linalg.norm(a - e, axis=-1).sum(axis=-1)
    if per_t.size < 2:
        return 0.0
    return float(dt * (per_t.sum() - 0.5 * (per_t[0] + per_t[-1])))
