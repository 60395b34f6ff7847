"""Keyframe resolution: named poses, explicit joints and reaches (``reach``, ``reach_point``, ``reach_local``,
``point``) solved by the puppet's own inverse kinematics (damped least squares on the numpy forward
kinematics, over the arm's six joints and the waist). Mixed into :class:`sim.demonstrator.puppet.Demonstrator`."""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.demonstrator.joints import ARM_JOINTS, JOINT_INDEX, LINK_PREFIX, joint_limits
from sim.demonstrator.script import DemoScript, Keyframe, pose_library

if TYPE_CHECKING:
    from sim.demonstrator.grasp import Held
    from sim.demonstrator.kinematics import Kinematics
    from sim.scene_config import DemonstratorConfig, SceneConfig
    from sim.world import World

log = logging.getLogger("sim.demonstrator")


class ReachMixin:
    """Turns keyframes into joint vectors for the puppet's current world, root and held objects."""

    world: World | None
    kin: Kinematics
    root: np.ndarray
    config: DemonstratorConfig
    scene_config: SceneConfig
    held: dict[str, Held]
    _pinch: dict[str, Any]

    def _apply_named(
        self,
        q: np.ndarray,
        arm_pose: str | None,
        sides: tuple[str, ...],
        hand_pose: str | None,
        script: DemoScript | None = None,
    ) -> None:
        lib = pose_library()
        for side in sides:
            if arm_pose is not None:
                values = script.arm_pose(arm_pose) if script else lib.arm[arm_pose]
                for jn, v in values.items():
                    q[JOINT_INDEX[f"{side}_{jn}"]] = v
            if hand_pose is not None:
                values = script.hand_pose(hand_pose) if script else lib.hand[hand_pose]
                for jn, v in values.items():
                    q[JOINT_INDEX[f"{side}_{jn}"]] = v

    def _resolve(self, script: DemoScript, kf: Keyframe, prev: np.ndarray) -> np.ndarray:
        q = prev.copy()
        self._apply_named(q, kf.pose, kf.sides, kf.hand, script)
        for jn, v in kf.joints.items():
            q[JOINT_INDEX[jn]] = v
        if (
            kf.reach is not None
            or kf.reach_point is not None
            or kf.reach_local is not None
            or kf.point is not None
        ):
            q = self._solve_keyframe(kf, q)
        return q

    def _named_target(self, name: str, held: str | None) -> tuple[np.ndarray, bool]:
        """World point for a reach target name and whether it is an object to grasp (not a table place)."""
        assert self.world is not None
        if name in self.world.objects:
            return self.world.object_position(name), True
        return np.asarray(self.world.targets[name], dtype=float), False

    def _table_point(self, xy: tuple[float, float]) -> np.ndarray:
        return self.scene_config.table.to_world((xy[0], xy[1], 0.0))

    def _palm_normal(self, palm: str, local: tuple[float, float, float] | None = None) -> np.ndarray | None:
        if local is not None:
            n = self.root[:3, :3] @ np.asarray(local, dtype=float)
            return n / np.linalg.norm(n)
        if palm == "down":
            return np.array([0.0, 0.0, -1.0])
        if palm == "up":
            return np.array([0.0, 0.0, 1.0])
        if palm == "forward":
            return self.root[:3, 0].copy()
        return None

    def _solve_keyframe(self, kf: Keyframe, q: np.ndarray) -> np.ndarray:
        side = kf.side
        n_des = self._palm_normal(kf.palm, kf.palm_local)
        f_des = None
        if kf.fingers_local is not None and n_des is not None:
            f = self.root[:3, :3] @ np.asarray(kf.fingers_local, dtype=float)
            f = f - (f @ n_des) * n_des
            f_des = f / np.linalg.norm(f)
        held = self.held.get(side)
        held_name = held.name if held is not None else None
        pinch = kf.grip == "pinch" or (
            kf.grip == "auto"
            and isinstance(kf.reach, str)
            and self.world is not None
            and kf.reach in self.world.objects
            and self.world.config.object(kf.reach).kind == "small_sphere"
        )
        if held is not None:
            g_local = held.rel[:3, 3].copy()
        else:
            g_local = self._pinch[side] if pinch else self.kin.hand.grasp_point
        offset = np.asarray(kf.offset, dtype=float)
        if kf.point is not None:
            target = (
                self._named_target(kf.point, held_name)[0]
                if isinstance(kf.point, str)
                else self._table_point(kf.point)
            ) + offset
            shoulder = self.kin.fk(self.root, q)[self.kin.link_index[f"{LINK_PREFIX}{side}_shoulder_a"]][
                :3, 3
            ]
            u = target - shoulder
            dist = float(np.linalg.norm(u))
            reach = (
                self.config.body.upper_arm + self.config.body.forearm + float(self.kin.hand.grasp_point[0])
            )
            u = u / max(dist, 1e-9)
            goal = shoulder + u * max(min(0.9 * reach, dist - 0.08), 0.1)  # arm nearly straight
            # the fingers (palm x axis) along the line of sight from the shoulder to the target
            return self._ik(q, side, goal, u, self.kin.hand.grasp_point, what=f"point at {kf.point}", axis=0)
        if kf.reach is not None:
            if isinstance(kf.reach, str):
                p, is_object = self._named_target(kf.reach, held_name)
                if is_object and kf.reach != held_name and not pinch:
                    # touch the object's near side: its support point toward the palm
                    assert self.world is not None
                    d = n_des if n_des is not None else np.array([0.0, 0.0, -1.0])
                    p = p - d * self.world.half_extent(kf.reach, d)
                elif held_name is not None and not is_object:
                    p = p + np.array([0.0, 0.0, self._held_support(held_name)])
            else:
                p = self._table_point(kf.reach)
                if held_name is not None:
                    p = p + np.array([0.0, 0.0, self._held_support(held_name)])
            what = f"reach {kf.reach}"
        elif kf.reach_point is not None:
            p, what = np.asarray(kf.reach_point, dtype=float), f"reach_point {kf.reach_point}"
        else:
            assert kf.reach_local is not None
            p = self.root[:3, :3] @ np.asarray(kf.reach_local, dtype=float) + self.root[:3, 3]
            what = f"reach_local {kf.reach_local}"
        return self._ik(q, side, p + offset, n_des, g_local, what=what, f_des=f_des)

    def _held_support(self, name: str) -> float:
        assert self.world is not None
        return self.world.half_extent(name, np.array([0.0, 0.0, -1.0]))

    def _ik(
        self,
        q0: np.ndarray,
        side: str,
        goal: np.ndarray,
        n_des: np.ndarray | None,
        g_local: np.ndarray,
        what: str = "",
        axis: int = 2,
        f_des: np.ndarray | None = None,
    ) -> np.ndarray:
        """Inverse kinematics of the arm of ``side`` plus the waist: put the palm point ``g_local`` (palm
        frame) at ``goal`` with the palm's ``axis`` (2: the palm normal, 0: the finger direction) along
        ``n_des`` (None: free) and, when ``f_des`` is given (with ``axis`` 2), the fingers (palm x) along
        it (an orientation the arm cannot take there, the point missed by over 5 mm, gives way to the palm
        normal alone). Seeds: the current posture (kept if it gets there, for smooth motion), then the
        library's ``reach_seed``; the better result wins. Deterministic."""
        seeds = [q0.copy()]
        alt = q0.copy()
        self._apply_named(alt, "reach_seed", (side,), None)
        seeds.append(alt)
        best, best_pos = q0, math.inf
        for r, f in enumerate((f_des, None) if f_des is not None else (None,)):
            if r == 1 and best_pos <= 5e-3:
                break
            cand, cand_cost, cand_pos = q0, math.inf, math.inf
            for i, seed in enumerate(seeds):
                q, pos_err, n_err = self._dls(seed, side, goal, n_des, g_local, axis, f_des=f)
                cost = pos_err + 0.02 * n_err
                if cost < cand_cost - 1e-9:
                    cand, cand_cost, cand_pos = q, cost, pos_err
                if i == 0 and pos_err < 2e-3 and n_err < 0.1:
                    break  # the current posture leads there: keep that branch (smooth motion between keyframes)
            if r == 0 or cand_pos < best_pos:
                best, best_pos = cand, cand_pos
        if best_pos > 0.01:
            log.warning("demonstrator (%s arm) cannot %s: off by %.1f cm", side, what, best_pos * 100)
        return best

    def _dls(
        self,
        q: np.ndarray,
        side: str,
        goal: np.ndarray,
        n_des: np.ndarray | None,
        g_local: np.ndarray,
        axis: int = 2,
        iters: int = 150,
        f_des: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float, float]:
        """Damped least squares for the palm point and one palm axis (and, with ``f_des``, the palm's x axis
        too: the whole orientation; the orientation error returned is then the sum of both axes'); in the
        null space of that task the joints drift toward mid-range and the waist toward upright (it leans
        only when the arm needs it)."""
        q = q.copy()
        names = ["waist_pitch"] + [f"{side}_{j}" for j in ARM_JOINTS]
        idx = [JOINT_INDEX[n] for n in names]
        lo = np.array([joint_limits(n)[0] for n in names])
        hi = np.array([joint_limits(n)[1] for n in names])
        pref = np.where(np.arange(len(names)) == 0, 0.0, 0.5 * (lo + hi))
        k_null = np.array([0.3] + [0.05] * len(ARM_JOINTS))
        palm_i = self.kin.link_index[f"{LINK_PREFIX}{side}_palm"]
        w_n, lam = 0.3, 0.02
        pos_err = n_err = math.inf
        for _ in range(iters):
            T, axes = self.kin.joint_frames(self.root, q)
            palm = T[palm_i]
            g = palm[:3, :3] @ g_local + palm[:3, 3]
            n = palm[:3, axis]
            e_pos = goal - g
            pos_err = float(np.linalg.norm(e_pos))
            if n_des is not None:
                e_n = n_des - n
                n_err = float(np.linalg.norm(e_n))
                e = np.concatenate([e_pos, w_n * e_n])
            else:
                n_err = 0.0
                e = e_pos
            if f_des is not None:
                fx = palm[:3, 0]
                e_f = f_des - fx
                n_err += float(np.linalg.norm(e_f))
                e = np.concatenate([e, w_n * e_f])
            if pos_err < 2e-4 and n_err < 2e-3:
                break
            J = np.zeros((e.shape[0], len(idx)))
            for c, jn in enumerate(names):
                a, o = axes[jn]
                J[:3, c] = np.cross(a, g - o)
                if n_des is not None:
                    J[3:6, c] = w_n * np.cross(a, n)
                if f_des is not None:
                    J[-3:, c] = w_n * np.cross(a, fx)
            J_pinv = J.T @ np.linalg.inv(J @ J.T + lam * lam * np.eye(J.shape[0]))
            dq = J_pinv @ e + (np.eye(len(idx)) - J_pinv @ J) @ (-k_null * (q[idx] - pref))
            norm = float(np.linalg.norm(dq))
            if norm > 0.3:
                dq *= 0.3 / norm
            q[idx] = np.clip(q[idx] + dq, lo, hi)
        return q, pos_err, n_err

