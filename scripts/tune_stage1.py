"""Offline tuning of stage-1 defaults (babbling box, LWR hyper-parameters, redundancy optimisation).

Run from the repository root:  .venv/bin/python scripts/tune_stage1.py [--search] [--quick]

Synthetic babbling data exactly as the robot senses it when the eyes fixate the hand marker: joints
arm_1..arm_4 along a continuous minimum-jerk trajectory between uniform random targets in the box (30 Hz,
one sample per tick, 20-40 ticks per move), arm_5/arm_6 at HOME; I = gaze_angles(marker) (+ noise),
vergence = mean of vergence_angles(marker, I).  Uses sim.kinematics only for ground truth (batched FK below
is checked against kin.link_poses / gaze_angles / vergence_angles at start-up).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim import kinematics as kin  # noqa: E402
from sim.params import DEFAULT  # noqa: E402
from sim.robot import HOME, JOINT_LIMITS  # noqa: E402
from skills import lwr  # noqa: E402
from skills.redundancy import ComfortCost, lwr_map, optimise_redundant  # noqa: E402

P = DEFAULT
TABLE_Z = P.workspace.table_height if hasattr(P, "workspace") else 0.75
ARM = ("arm_1", "arm_2", "arm_3", "arm_4")
Q_HOME = np.array([HOME[j] for j in ARM])
Q56 = np.array([HOME["arm_5"], HOME["arm_6"]])
LIM = np.array([JOINT_LIMITS[j] for j in ARM])
PAN_LIM = JOINT_LIMITS["head_pan"]
TILT_LIM = JOINT_LIMITS["head_tilt"]
VERG_LIM = JOINT_LIMITS["eye_left_verge"]
FY = (240 / 2.0) / np.tan(np.radians(60.0) / 2.0)  # sim.body_sim default camera: 320x240, fovy 60 deg, fx = fy
HALF_FOV_X = float(np.arctan(160.0 / FY))
HALF_FOV_Y = float(np.arctan(120.0 / FY))
GAZE_MARGIN = 0.1  # rad kept from the pan/tilt limits (the eyes must be able to track beyond the box)

# ------------------------------------------------------------------------------------ batched kinematics


def _mdh_batch(a: float, alpha: float, d: float, theta: np.ndarray) -> np.ndarray:
    n = theta.shape[0]
    ca, sa = np.cos(alpha), np.sin(alpha)
    ct, st = np.cos(theta), np.sin(theta)
    t = np.zeros((n, 4, 4))
    t[:, 0, 0], t[:, 0, 1], t[:, 0, 3] = ct, -st, a
    t[:, 1, 0], t[:, 1, 1], t[:, 1, 2], t[:, 1, 3] = st * ca, ct * ca, -sa, -sa * d
    t[:, 2, 0], t[:, 2, 1], t[:, 2, 2], t[:, 2, 3] = st * sa, ct * sa, ca, ca * d
    t[:, 3, 3] = 1.0
    return t


_W_A0 = kin.world_T_arm0(P)
_W_H0 = kin.world_T_head0(P)
_H0_W = kin.invert(_W_H0)
_ROWS = P.arm.joints()


def arm_frames(q4: np.ndarray) -> list[np.ndarray]:
    """q4 (N, 4) -> world frames 1..6 (each (N, 4, 4)); arm_5, arm_6 at HOME."""
    q4 = np.atleast_2d(q4)
    n = q4.shape[0]
    q = np.concatenate([q4, np.broadcast_to(Q56, (n, 2))], axis=1)
    t = np.broadcast_to(_W_A0, (n, 4, 4))
    out = []
    for i, row in enumerate(_ROWS):
        t = t @ _mdh_batch(row.a, row.alpha, row.d, q[:, i] + row.offset)
        out.append(t)
    return out


_PALM_T_MARKER = kin.palm_T_marker(P)


def _hand_points_local() -> np.ndarray:
    """Points in the palm frame that must stay above the table: fingertips (hand open), palm box corners,
    wrist cylinder ends, marker bottom."""
    poses = kin.link_poses(HOME)
    inv_palm = kin.invert(poses["palm"])
    pts = [inv_palm @ np.array([*p, 1.0]) for p in kin.fingertip_positions(HOME).values()]
    h = P.hand
    th, hw = h.palm_thickness / 2.0 + h.pulp_depth, h.palm_width / 2.0
    for x in (-th, th):
        for y in (h.palm_start, h.palm_length):
            for z in (-hw, hw):
                pts.append(np.array([x, y, z, 1.0]))
    for z in (-0.028, 0.028):
        pts.append(np.array([0.0, 0.0, z, 1.0]))
    return np.array(pts)  # (K, 4)


HAND_PTS = _hand_points_local()


def marker_pos(q4: np.ndarray) -> np.ndarray:
    f = arm_frames(q4)
    return (f[5] @ _PALM_T_MARKER)[:, :3, 3]


def gaze_batch(p: np.ndarray) -> np.ndarray:
    """World points (N, 3) -> (pan, tilt, vergence mean) (N, 3), per-eye vergence (N, 2)."""
    ph = (np.concatenate([p, np.ones((p.shape[0], 1))], axis=1) @ _H0_W.T)[:, :3]
    x, y, z = ph.T
    pan = np.arctan2(y, x)
    r = np.hypot(x, y)
    tilt = np.arctan2(-z, r - P.head.tilt_offset)
    pan_row, tilt_row = P.head.joints()
    head = np.broadcast_to(_W_H0, (p.shape[0], 4, 4))
    head = head @ _mdh_batch(pan_row.a, pan_row.alpha, pan_row.d, pan + pan_row.offset)
    head = head @ _mdh_batch(tilt_row.a, tilt_row.alpha, tilt_row.d, tilt + tilt_row.offset)
    verg = []
    for eye in ("left", "right"):
        base_row, verge_row = P.head.eye_rows(eye)
        e = head @ kin.joint_transform(base_row, 0.0) @ kin.joint_transform(verge_row, 0.0)
        e_inv_R = np.transpose(e[:, :3, :3], (0, 2, 1))
        local = np.einsum("nij,nj->ni", e_inv_R, p - e[:, :3, 3])
        verg.append(np.arctan2(local[:, 1], local[:, 0]))
    verg = np.stack(verg, axis=1)
    return np.stack([pan, tilt, verg.mean(axis=1)], axis=1), verg


def eye_positions(gz: np.ndarray) -> np.ndarray:
    """(N, 3) pan/tilt/... -> (N, 2, 3) eye optical centres (vergence does not move them)."""
    pan_row, tilt_row = P.head.joints()
    n = gz.shape[0]
    head = np.broadcast_to(_W_H0, (n, 4, 4))
    head = head @ _mdh_batch(pan_row.a, pan_row.alpha, pan_row.d, gz[:, 0] + pan_row.offset)
    head = head @ _mdh_batch(tilt_row.a, tilt_row.alpha, tilt_row.d, gz[:, 1] + tilt_row.offset)
    out = []
    for eye in ("left", "right"):
        base_row, _ = P.head.eye_rows(eye)
        out.append((head @ kin.joint_transform(base_row, 0.0))[:, :3, 3])
    return np.stack(out, axis=1)


def _seg_dist(p: np.ndarray, a: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Min distance between segments p-a (sight line) and c-d (arm capsule axis), batched (N, 3); sampled."""
    s = np.linspace(0, 1, 41)[None, :, None]
    line = p[:, None, :] + s * (a - p)[:, None, :]  # (N, S, 3)
    cd = d - c
    t = np.einsum("nsk,nk->ns", line - c[:, None, :], cd) / np.einsum("nk,nk->n", cd, cd)[:, None]
    t = np.clip(t, 0, 1)
    closest = c[:, None, :] + t[..., None] * cd[:, None, :]
    return np.linalg.norm(line - closest, axis=2).min(axis=1)


def check(q4: np.ndarray) -> dict[str, np.ndarray]:
    """Per-sample constraint values for postures q4 (N, 4)."""
    f = arm_frames(q4)
    palm = f[5]
    marker = (palm @ _PALM_T_MARKER)[:, :3, 3]
    hand_z = np.einsum("nij,kj->nki", palm, HAND_PTS)[:, :, 2].min(axis=1)
    gz, verg = gaze_batch(marker)
    eyes = eye_positions(gz)
    # arm capsules (urdf_gen.link_shapes): upper arm in frame 3 (z from -l1+0.06 to -0.03, r 0.036),
    # forearm in frame 5 (z from -l2+0.07 to -0.035, r 0.03); elbow housing ~ frame 4 origin.
    def pt(fr, z):
        return (fr @ np.array([0, 0, z, 1.0]))[:, :3]

    caps = [(pt(f[2], -P.arm.l1 + 0.06), pt(f[2], -0.03), 0.036),
            (pt(f[4], -P.arm.l2 + 0.07), pt(f[4], -0.035), 0.030),
            (pt(f[2], -0.03), pt(f[4], -P.arm.l2 + 0.07), 0.036)]
    clear = np.full(q4.shape[0], np.inf)
    back = np.full(q4.shape[0], np.inf)
    for e in range(2):
        eye = eyes[:, e]
        # stop the sight line 2 marker radii before the marker (the marker's own surroundings: the hand)
        v = marker - eye
        end = marker - 2 * P.hand.marker_radius * v / np.linalg.norm(v, axis=1, keepdims=True)
        for c, d, rad in caps:
            clear = np.minimum(clear, _seg_dist(eye, end, c, d) - rad - P.hand.marker_radius)
        # back of the hand (+x palm) facing the eye: cosine between palm +x and marker->eye
        back = np.minimum(back, np.einsum("ni,ni->n", palm[:, :3, 0], -v) / np.linalg.norm(v, axis=1))
    elbow_z = np.minimum(pt(f[4], -P.arm.l2 + 0.07)[:, 2], pt(f[2], -0.03)[:, 2])
    hand_xy = np.einsum("nij,kj->nki", palm, HAND_PTS)
    return {"hand_x_min": hand_xy[:, :, 0].min(axis=1), "hand_y_max": hand_xy[:, :, 1].max(axis=1),
            "marker_z": marker[:, 2], "hand_z": hand_z, "arm_z": elbow_z, "pan": gz[:, 0], "tilt": gz[:, 1],
            "verg_min": verg.min(axis=1), "verg_max": verg.max(axis=1), "clear": clear, "back_cos": back}


def ok_mask(c: dict[str, np.ndarray], occlusion: bool = True) -> np.ndarray:
    m = ((c["marker_z"] > 0.78) & (c["hand_z"] > 0.76) & (c["arm_z"] > TABLE_Z + 0.04)
         & (c["pan"] > PAN_LIM[0] + GAZE_MARGIN) & (c["pan"] < PAN_LIM[1] - GAZE_MARGIN)
         & (c["tilt"] > TILT_LIM[0] + GAZE_MARGIN) & (c["tilt"] < TILT_LIM[1] - GAZE_MARGIN)
         & (c["verg_min"] > VERG_LIM[0]) & (c["verg_max"] < VERG_LIM[1]))
    if occlusion:
        m &= (c["clear"] > 0.0) & (c["back_cos"] > 0.0)
    return m


def verify_fk() -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        q4 = rng.uniform(LIM[:, 0], LIM[:, 1])
        qd = dict(HOME)
        qd.update(dict(zip(ARM, q4, strict=True)))
        m_ref = kin.link_poses(qd)["hand_marker"][:3, 3]
        m = marker_pos(q4[None])[0]
        g_ref = kin.gaze_angles(m_ref)
        v_ref = np.mean(kin.vergence_angles(m_ref, g_ref))
        g = gaze_batch(m[None])[0][0]
        assert np.allclose(m, m_ref, atol=1e-9), (m, m_ref)
        assert np.allclose(g, [*g_ref, v_ref], atol=1e-9), (g, g_ref, v_ref)
        palm = kin.link_poses(qd)["palm"]
        tips = np.array(list(kin.fingertip_positions(qd).values()))
        mine = (palm @ HAND_PTS[:5].T).T[:, :3]
        assert np.allclose(tips, mine, atol=1e-9)


# ------------------------------------------------------------------------------------------ babbling box


def box_samples(lo: np.ndarray, hi: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    corners = np.array(np.meshgrid(*[[0, 0.5, 1]] * 4, indexing="ij")).reshape(4, -1).T  # 81 grid points
    return np.vstack([lo + corners * (hi - lo), rng.uniform(lo, hi, (n, 4))])


def search_box(rng: np.random.Generator, iters: int = 3000):
    """Greedy random search (what produced BOX_LO/BOX_HI): start from a small valid box, perturb centre and
    half-ranges, keep a candidate when it is valid on 150 and then 500 random samples (+ the 81-point grid)
    and it increases sum(log(min(half, 0.275))) (ranges above 0.55 rad earn nothing more)."""
    def valid(c, h, n):
        return ok_mask(check(box_samples(c - h, c + h, n, rng))).all()

    c_a, h0, c0 = np.array([-0.665, -0.695, -0.27, -1.36]), np.full(4, 0.08), None
    while c0 is None:  # seed: a small valid box near box A's centre
        c = np.clip(c_a + rng.normal(0, 0.15, 4), LIM[:, 0] + h0, LIM[:, 1] - h0)
        c0 = c if valid(c, h0, 100) else None
    s0 = -np.inf
    for _ in range(iters):
        h = np.clip(h0 * np.exp(rng.normal(0, 0.04, 4)), 0.05, 0.6)
        c = np.clip(c0 + rng.normal(0, 0.02, 4), LIM[:, 0] + h, LIM[:, 1] - h)
        s = np.sum(np.log(np.minimum(h, 0.275))) + 0.01 * np.sum(np.log(h))
        if s > s0 and valid(c, h, 150) and valid(c, h, 500):
            s0, c0, h0 = s, c, h
    return c0 - h0, c0 + h0


# ---------------------------------------------------------------------------------------- data generation


def babble(lo: np.ndarray, hi: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Continuous babbling: minimum-jerk moves between uniform random targets, 20-40 ticks each."""
    out = [rng.uniform(lo, hi)]
    while len(out) < n + 1:
        a, b = out[-1], rng.uniform(lo, hi)
        ticks = int(rng.integers(20, 41))
        s = np.arange(1, ticks + 1) / ticks
        s = 10 * s**3 - 15 * s**4 + 6 * s**5
        out.extend(a + s[:, None] * (b - a))
    return np.array(out[1 : n + 1])


def sense(q4: np.ndarray, rng: np.random.Generator, noise_I: float, noise_v: float) -> np.ndarray:
    """Postures (N, 4) -> sensed gaze (pan/az, tilt/el, vergence) (N, 3) with noise."""
    g, _ = gaze_batch(marker_pos(q4))
    g = g.copy()
    g[:, :2] += rng.normal(0, noise_I, (len(g), 2))
    g[:, 2] += rng.normal(0, noise_v, len(g))
    return g


# --------------------------------------------------------------------------------------------- LWR runs

CHECKPOINTS = (250, 500, 1000, 2000)


def train_eval(X, Y, Xt, Yt, cfg, tol, checkpoints=CHECKPOINTS, per_out_tol=None):
    """Online LWR on (X, Y); at each checkpoint the fraction of held-out predictions within tol (all outputs
    at once, and per output). Returns (results, state, update_s, predict_s)."""
    st = lwr.init(X.shape[1], Y.shape[1], **cfg)
    res = {}
    t_up = 0.0
    for i in range(len(X)):
        t0 = time.perf_counter()
        st = lwr.update(st, X[i], Y[i])
        t_up += time.perf_counter() - t0
        if i + 1 in checkpoints:
            e = np.abs(lwr.predict(st, Xt) - Yt)
            tl = np.broadcast_to(np.asarray(tol if per_out_tol is None else per_out_tol, float), (Y.shape[1],))
            res[i + 1] = {"all": float(np.mean(np.all(e <= tl, axis=1))),
                          "per": np.mean(e <= tl, axis=0).round(3).tolist(),
                          "med": np.median(e, axis=0).round(4).tolist(),
                          "p90": np.percentile(e, 90, axis=0).round(4).tolist(),
                          "M": st.n_kernels}
    t0 = time.perf_counter()
    for x in Xt[:200]:
        lwr.predict(st, x)
    t_pr = (time.perf_counter() - t0) / 200
    return res, st, t_up / len(X), t_pr


def fmt(res):
    return "  ".join(f"{n}: {r['all']:.3f} {r['per']} M={r['M']}" for n, r in res.items())


# ------------------------------------------------------------------------------------------------ tests


def ang_err(g1: np.ndarray, g2: np.ndarray) -> np.ndarray:
    """Angle [rad] between head gaze directions (pan, tilt) g1 and g2 (N, 2): unit vectors in head base."""
    def d(g):
        # direction of the head's +x in the head base (pan about the head base z, tilt raising the gaze);
        # the tilt-axis offset only shifts the origin, the angle is between the two gaze directions
        return np.stack([np.cos(g[:, 1]) * np.cos(g[:, 0]), np.cos(g[:, 1]) * np.sin(g[:, 0]), -np.sin(g[:, 1])], 1)
    c = np.clip(np.einsum("ni,ni->n", d(g1), d(g2)), -1, 1)
    return np.arccos(c)


def reach_test(st, lo, hi, rng, n=500):
    """Open loop: g* = fixation of marker(q*), q = armhead(g*, arm_3 free) -> marker distance, gaze error."""
    qs = rng.uniform(lo, hi, (n, 4))
    m_star = marker_pos(qs)
    g_star, _ = gaze_batch(m_star)
    out = {}
    variants = {"own_arm3": qs[:, 2], "centre_arm3": np.full(n, 0.5 * (lo[2] + hi[2])),
                "random_start_arm3": rng.uniform(lo[2], hi[2], n)}
    for (name, a3), clip_box in [(v, False) for v in variants.items()] + [(("random_start_arm3+clip_box",
                                                                            variants["random_start_arm3"]), True)]:
        y = lwr.predict(st, np.column_stack([g_star, a3]))
        q = np.column_stack([y[:, 0], y[:, 1], a3, y[:, 2]])
        outside = np.any((q < lo - 1e-9) | (q > hi + 1e-9), axis=1)
        q = np.clip(q, lo, hi) if clip_box else np.clip(q, LIM[:, 0], LIM[:, 1])
        unsafe = ~ok_mask(check(q))
        m = marker_pos(q)
        dist = np.linalg.norm(m - m_star, axis=1)
        g, _ = gaze_batch(m)
        dpan, dtilt = np.abs(g[:, 0] - g_star[:, 0]), np.abs(g[:, 1] - g_star[:, 1])
        ang = ang_err(g[:, :2], g_star[:, :2])
        out[name] = {"d_med_cm": 100 * float(np.median(dist)), "d_p99_cm": 100 * float(np.percentile(dist, 99)),
                     "d_max_cm": 100 * float(dist.max()), "within8cm": float(np.mean(dist < 0.08)),
                     "in_fov_0.4": float(np.mean((dpan < 0.4) & (dtilt < 0.4 * HALF_FOV_Y / HALF_FOV_X))),
                     "in_fov_cam": float(np.mean((dpan < HALF_FOV_X) & (dtilt < HALF_FOV_Y))),
                     "fovea_0.05": float(np.mean(ang < 0.05)), "ang_med": float(np.median(ang)),
                     "outside_box": float(np.mean(outside)), "unsafe": float(np.mean(unsafe))}
    return out


def forward_test(st, lo, hi, rng, n=1000):
    qs = rng.uniform(lo, hi, (n, 4))
    g, _ = gaze_batch(marker_pos(qs))
    e = np.abs(lwr.predict(st, qs) - g)
    return {"med": np.median(e, 0).round(4).tolist(), "p90": np.percentile(e, 90, 0).round(4).tolist(),
            "frac_pt<0.02_v<0.005": float(np.mean((e[:, 0] < 0.02) & (e[:, 1] < 0.02) & (e[:, 2] < 0.005)))}


def redundancy_test(st, lo, hi, rng, n=20, step=0.1, iters=60, weights=None, far=False):
    """far: the start's redundant joints (arm_3, arm_4) in the outer quarter of their box range on both
    sides (away from the comfort centre), non-redundant uniform."""
    mu = 0.5 * (lo + hi)
    cost = ComfortCost(mu=mu, weights=weights)
    g, dg = lwr_map(st, 2)
    red, errs, moved = [], [], []
    for _ in range(n):
        q0 = rng.uniform(lo, hi)
        if far:
            u = rng.uniform(0.75, 1.0, 2) * rng.choice([-1, 1], 2)
            q0[2:] = mu[2:] + u * 0.5 * (hi[2:] - lo[2:])
        I_star = gaze_batch(marker_pos(q0[None]))[0][0, :2]
        r = optimise_redundant(g, dg, I_star, q0[2:], cost, step=step, iters=iters,
                               r_bounds=(lo[2:], hi[2:]), tol=1e-4)
        qf = r.theta[-1]
        c0 = cost.value(q0)
        red.append(1 - cost.value(qf) / c0)
        If = gaze_batch(marker_pos(qf[None]))[0][0, :2]
        errs.append(float(ang_err(If[None], I_star[None])[0]))
        moved.append(float(np.max(np.abs(qf - q0))))
    red, errs = np.array(red), np.array(errs)
    return {"red_med": float(np.median(red)), "red_min": float(red.min()), "frac_red>=0.4": float(np.mean(red >= 0.4)),
            "err_med": float(np.median(errs)), "err_max": float(errs.max()),
            "frac_err<=0.023": float(np.mean(errs <= 0.023)), "max_joint_move_med": float(np.median(moved))}


# ---------------------------------------------------------------------------------------------- configs

# box A (--box A): valid only with GAZE_MARGIN = 0 (pan reaches 1.045 of the 1.047 limit); not recommended
BOX_LO = np.array([-0.785, -0.97, -0.54, -1.57])
BOX_HI = np.array([-0.545, -0.42, 0.0, -1.15])
# box B (default): also every gaze >= 0.1 rad inside the pan/tilt limits (GAZE_MARGIN = 0.1), --box-search
BOX_B_LO = np.array([-0.785, -0.74, -0.535, -1.57])
BOX_B_HI = np.array([-0.495, -0.19, 0.0, -1.22])
SMM_CFG = dict(width=np.array([0.12, 0.12, 0.15, 0.15]), threshold=1.0, forgetting=1.0, ridge=1e-6,
               max_kernels=400)
ARMHEAD_CFG = dict(width=np.array([0.1, 0.1, 0.012, 0.15]), threshold=1.0, forgetting=1.0, ridge=1e-6,
                   max_kernels=400)
FWD_CFG = dict(width=np.array([0.15, 0.15, 0.15, 0.15]), threshold=1.0, forgetting=1.0, ridge=1e-6,
               max_kernels=400)
NOISE_I, NOISE_V = 0.002, 0.001
RED_STEP, RED_ITERS = 0.1, 60


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--search", action="store_true", help="grid over LWR settings (slow)")
    ap.add_argument("--box-search", action="store_true")
    ap.add_argument("--box", choices=("A", "B"), default="B")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    t_start = time.time()
    verify_fk()
    c = check(Q_HOME[None])
    print("HOME:", {k: round(float(v[0]), 3) for k, v in c.items()})

    # ---- 1. box
    if args.box_search:
        lo, hi = search_box(rng)
        print("search_box ->", lo.round(3).tolist(), hi.round(3).tolist())
    global GAZE_MARGIN
    if args.box == "A":
        GAZE_MARGIN = 0.0
    lo, hi = (BOX_LO, BOX_HI) if args.box == "A" else (BOX_B_LO, BOX_B_HI)
    qv = box_samples(lo, hi, 20000, rng)
    cv = check(qv)
    print(f"\n[1] box lo {lo.tolist()} hi {hi.tolist()} ranges {(hi - lo).round(3).tolist()} (HOME {Q_HOME.tolist()})")
    print(f"    20k check: valid {ok_mask(cv).mean():.4f} (no occlusion test {ok_mask(cv, False).mean():.4f})")
    for k, v in cv.items():
        print(f"      {k:9s} min {v.min():8.3f} max {v.max():8.3f}")
    # ---- data
    N = 2000
    q_tr = babble(lo, hi, N, rng)
    g_tr = sense(q_tr, rng, NOISE_I, NOISE_V)
    q_te = rng.uniform(lo, hi, (1000, 4))
    g_te, _ = gaze_batch(marker_pos(q_te))
    print(f"    gaze range on training data: pan [{g_tr[:,0].min():.3f},{g_tr[:,0].max():.3f}] "
          f"tilt [{g_tr[:,1].min():.3f},{g_tr[:,1].max():.3f}] verg [{g_tr[:,2].min():.4f},{g_tr[:,2].max():.4f}]")

    # ---- 2. min-order SMM
    X = np.column_stack([g_tr[:, :2], q_tr[:, 2:]])
    Y = q_tr[:, :2]
    Xt = np.column_stack([g_te[:, :2], q_te[:, 2:]])
    Yt = q_te[:, :2]
    if args.search:
        for wI in (0.04, 0.06, 0.1):
            for wr in (0.1, 0.15, 0.25):
                for thr in (0.8, 1.0, 1.3):
                    cfg = dict(SMM_CFG, width=np.array([wI, wI, wr, wr]), threshold=thr)
                    res, st, tu, tp = train_eval(X, Y, Xt, Yt, cfg, 0.05)
                    print(f"  SMM wI={wI} wr={wr} thr={thr}: {fmt(res)} upd {tu*1e3:.2f}ms")
    res, smm, tu, tp = train_eval(X, Y, Xt, Yt, SMM_CFG, 0.05)
    print("\n[2] SMM", {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in SMM_CFG.items()})
    for n, r in res.items():
        print(f"    after {n}: frac both<0.05 {r['all']:.3f} per joint {r['per']} median {r['med']} p90 {r['p90']} "
              f"kernels {r['M']}")
    print(f"    update {tu*1e3:.3f} ms/sample (mean over 2000), predict {tp*1e3:.3f} ms/sample")
    # forgetting check
    for lam in (0.999,):
        r2, _, _, _ = train_eval(X, Y, Xt, Yt, dict(SMM_CFG, forgetting=lam), 0.05)
        print(f"    (forgetting {lam}: {fmt(r2)})")

    # ---- 3. arm-head and forward maps
    Xa = np.column_stack([g_tr, q_tr[:, 2]])
    Ya = q_tr[:, [0, 1, 3]]
    Xat = np.column_stack([g_te, q_te[:, 2]])
    Yat = q_te[:, [0, 1, 3]]
    if args.search:
        for wv in (0.008, 0.012, 0.02):
            for wa in (0.06, 0.1):
                for w3 in (0.15, 0.25):
                    cfg = dict(ARMHEAD_CFG, width=np.array([wa, wa, wv, w3]))
                    res_a, st_a, tu_a, _ = train_eval(Xa, Ya, Xat, Yat, cfg, 0.05, checkpoints=(500, 2000))
                    rt = reach_test(st_a, lo, hi, np.random.default_rng(5), 300)
                    print(f"  AH wa={wa} wv={wv} w3={w3}: {fmt(res_a)} own {rt['own_arm3']['within8cm']:.3f} "
                          f"ctr {rt['centre_arm3']['within8cm']:.3f} rnd {rt['random_start_arm3']['within8cm']:.3f}")
    print("\n[3] arm-head map", {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in ARMHEAD_CFG.items()},
          f"noise pan/tilt {NOISE_I} vergence {NOISE_V}")
    for n_s in (500, 2000):
        res_a, st_a, tu_a, tp_a = train_eval(Xa[:n_s], Ya[:n_s], Xat, Yat, ARMHEAD_CFG, 0.05, checkpoints=(n_s,))
        r = res_a[n_s]
        print(f"    after {n_s}: held-out (arm_1,arm_2,arm_4) all<0.05 {r['all']:.3f} per {r['per']} med {r['med']} "
              f"kernels {r['M']}; update {tu_a*1e3:.3f} ms predict {tp_a*1e3:.3f} ms")
        for name, v in reach_test(st_a, lo, hi, np.random.default_rng(7), 1000).items():
            print(f"      reach {name:18s} " + " ".join(f"{k} {x:.3f}" for k, x in v.items()))
    Xf = q_tr
    Yf = np.column_stack([g_tr])
    if args.search:
        for w in (0.1, 0.15, 0.25):
            for thr in (1.0, 1.3):
                cfg = dict(FWD_CFG, width=np.full(4, w), threshold=thr)
                res_f, st_f, _, _ = train_eval(Xf, Yf, q_te, g_te, cfg, None, checkpoints=(500, 2000),
                                               per_out_tol=[0.02, 0.02, 0.005])
                print(f"  FWD w={w} thr={thr}: {fmt(res_f)}")
    print("\n[3b] forward map", {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in FWD_CFG.items()})
    for n_s in (500, 2000):
        res_f, st_f, tu_f, tp_f = train_eval(Xf[:n_s], Yf[:n_s], q_te, g_te, FWD_CFG, None, checkpoints=(n_s,),
                                             per_out_tol=[0.02, 0.02, 0.005])
        r = res_f[n_s]
        print(f"    after {n_s}: |err| median (pan,tilt,verg) {r['med']} p90 {r['p90']} frac within (0.02,0.02,0.005) "
              f"{r['all']:.3f}; kernels {r['M']} update {tu_f*1e3:.3f} ms predict {tp_f*1e3:.3f} ms")

    # ---- 4. redundancy
    print("\n[4] redundancy (ComfortCost mu = babbling-box centre", (0.5 * (lo + hi)).round(3).tolist(), ")")
    wts = 1.0 / (0.5 * (hi - lo)) ** 2
    for n_s in (500, 2000):
        _, st_s, _, _ = train_eval(X[:n_s], Y[:n_s], Xt, Yt, SMM_CFG, 0.05, checkpoints=(n_s,))
        for label, kw in (("uniform starts, unweighted", {}), ("far starts, unweighted", {"far": True}),
                          ("far starts, weights 1/half_range^2", {"far": True, "weights": wts})):
            step = RED_STEP if "weights" not in kw else RED_STEP * float(np.min(1 / wts))
            rr = redundancy_test(st_s, lo, hi, np.random.default_rng(11), 20, step, RED_ITERS, **kw)
            print(f"    SMM after {n_s}, {label}, step {step:.4f} iters {RED_ITERS}: "
                  + " ".join(f"{k} {v:.3f}" for k, v in rr.items()))

    # ---- robustness: other seeds and vergence noise
    print("\n[5] robustness")
    for seed in (2, 3, 4):
        r_ = np.random.default_rng(seed)
        qs = babble(lo, hi, N, r_)
        gs = sense(qs, r_, NOISE_I, NOISE_V)
        res, _, _, _ = train_eval(np.column_stack([gs[:, :2], qs[:, 2:]]), qs[:, :2], Xt, Yt, SMM_CFG, 0.05)
        print(f"    SMM seed {seed}: {fmt(res)}")
    for nv in (0.0, 0.0005, 0.002, 0.004):
        r_ = np.random.default_rng(9)
        gs = sense(q_tr, r_, NOISE_I, nv)
        _, st_a, _, _ = train_eval(np.column_stack([gs, q_tr[:, 2]]), Ya, Xat, Yat, ARMHEAD_CFG, 0.05,
                                   checkpoints=(2000,))
        rt = reach_test(st_a, lo, hi, np.random.default_rng(7), 1000)["random_start_arm3"]
        print(f"    arm-head, vergence noise {nv}: reach (random-start arm_3) "
              + " ".join(f"{k} {x:.3f}" for k, x in rt.items()))
    print(f"\ntotal {time.time() - t_start:.1f} s")


if __name__ == "__main__":
    main()
