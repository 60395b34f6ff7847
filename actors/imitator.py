"""The imitator: action-level imitation of the demonstrator's arm gestures (thesis sections 4.1-4.3.2, Fig. 4.1).

The robot watches the demonstrator with its left eye, holding its gaze (``look_at``) while it does:

1. **Background** (:mod:`skills.background`, 4.3.1): when the caregiver says the demonstrator is away
   (``teacher/gesture`` ``away``), the empty scene's frames (after ``settle_frames``, for the head to stop) train
   a Gaussian per pixel on RGB normalised by blue, ``background_frames`` of them.
2. **Skin** (:mod:`skills.skin_net`): on the first frame of the first gesture the skin network (3 hidden units, on
   hue and saturation) is trained from that one image, the hand and face selected by the robot's own chapter-3 skin
   clustering (:func:`skills.skin.fit_skin_model`): the thesis selects them by hand.
3. **The demonstrator** (:func:`skills.demonstrator_view.observe`): the person template on the foreground, the
   elbow marker, the hand near it (Kalman-tracked), or why not (no person, no elbow, no hand): then the imitator
   says so (``imitator/state`` with ``missing``) and commands nothing: no guessing.
4. **VPT and map** (:mod:`skills.gesture_imitation`): ``vpt = 3d``: the 3D VPT (:func:`skills.vpt.vpt_3d`) under
   the eye's own pinhole (its intrinsics come with the image), the vertical from the head's angles
   (:func:`skills.arm_features.up_in_eye`, an upright demonstrator), continuity from the last frame weighed
   against the rest posture, retargeted to the robot's links, then the full-arm SMM the learner learned in stage 1
   (``learner/model/full_arm_smm``). ``vpt = 2d``: eq. 4.3 on the hand about the shoulder, a frontal plane, the
   free-elbow SMM (``learner/model/free_elbow_smm``) with the most comfortable elbow.
5. **Command**: the arm joint targets, smoothed by a first-order filter, on ``body/command/imitator``.

The link lengths are what the robot knows of bodies: its own, from self-observation (``robot_links_m``: the learner's
shoulder-sphere radius to the elbow marker, 0.304 m, and the elbow to hand markers), and a person's proportions
(``demo_links_m``, the shoulders and torso), as the thesis reconstructs "considering that s and the arm links
proportions were known in advance" (4.1.1).

State (checkpointed): the phase, the background model, the skin network, the hand tracker, the last VPT'd arm and
command, the learned maps.
"""

from __future__ import annotations

import json
import logging
from typing import Any

import numpy as np
from pydantic import Field

from runtime.actor import Actor, ActorConfig, Outputs
from runtime.lockstep import TickFrame, port
from runtime.registry import register
from runtime.state import ActorState, Array
from schemas.base import Message, NDArray
from schemas.body import EYE_KEYS, JOINTS_KEY, EyeImage, JointState, MotorCommand, command_key
from schemas.imitation import (
    GESTURE_CUE_KEY,
    IMITATION_KEY,
    GestureCue,
    GestureEvent,
    ImitationPhase,
    ImitationState,
    VptKind,
)
from schemas.learning import MODEL_KEY, ModelMessage
from skills import background, gesture_imitation, skin, skin_net, vpt
from skills.arm_features import up_in_eye
from skills.arm_smm import FreeElbowSMM, SequentialSMM
from skills.demonstrator_view import DemonstratorPoints, Missing, ViewConfig, observe

log = logging.getLogger(__name__)

HEAD = ("head_pan", "head_tilt", "eye_left_verge", "eye_right_verge")


class ImitatorConfig(ActorConfig):
    vpt: VptKind = Field(VptKind.THREE_D, description="3d: the 3D VPT and the full-arm SMM (im_3D); 2d: eq. 4.3 and "
                                                      "the free-elbow SMM (im_2D)")
    look_at: tuple[float, float, float] = Field((0.0, -0.2025, 0.018), description="the gaze held while watching "
                                                "(pan, tilt, vergence [rad]): the gestures scene's demonstrator's "
                                                "chest, 2 m ahead; every azimuth of fig-4.9 is in view from it")
    settle_frames: int = Field(15, ge=0, description="frames after the away cue before the background is learned")
    background_frames: int = Field(background.FRAMES_NEEDED, ge=2, description="empty-scene frames (thesis: ~100)")
    arm_joints: list[str] = Field(default_factory=lambda: ["arm_1", "arm_2", "arm_3", "arm_4"])
    robot_links_m: tuple[float, float] = Field((0.304, 0.31), description="shoulder to elbow marker, elbow to hand "
                                                                          "marker [m]: the SMM's features' links")
    demo_links_m: tuple[float, float] = Field((0.31, 0.28), description="a person's upper arm and forearm [m]")
    shoulder_width_m: float = Field(0.40, gt=0)
    torso_height_m: float = Field(0.64, gt=0, description="shoulders to hip (the seat) [m]")
    rest_posture: list[list[float]] = Field(default_factory=lambda: [[0.0, 0.0, 0.0], [0.0, -0.03, -0.31],
                                                                     [0.25, 0.0, -0.40]],
                                            description="a seated person's arm at rest in B (shoulder, elbow, wrist "
                                                        "[m]): where continuity starts, and its prior")
    prior_weight: float = Field(1.0, ge=0, description="the rest posture's weight against continuity (skills.vpt)")
    behind_m: float = Field(0.15, ge=0, description="how far behind the shoulder plane the arm may reach [m]")
    smoothing: float = Field(0.5, gt=0, le=1, description="the first-order filter's gain on the joint targets")
    mirror: bool = Field(True, description="2d: eq. 4.3's mirror (the same side of the body); False: the identity")
    plane_x_m: float = Field(0.25, description="2d: the frontal plane's depth in front of the shoulder [m]")
    joint_lower: list[float] = Field(default_factory=lambda: [-0.785, -0.74, -0.535, -1.57],
                                     description="2d: the comfort criterion's limits [rad]: the babbling box, where "
                                                 "the map is valid")
    joint_upper: list[float] = Field(default_factory=lambda: [-0.495, -0.19, 0.0, -1.22])
    seed: int = Field(0, ge=0)


class ImitatorState(ActorState):
    phase: ImitationPhase = ImitationPhase.WAITING
    settle: int = 0
    """Frames still to skip before learning the background."""
    bg_count: int = 0
    bg_mean: Array = np.zeros((0, 0, 2), dtype=np.float64)
    bg_m2: Array = np.zeros((0, 0, 2), dtype=np.float64)
    skin: dict[str, Any] | None = None
    tracker: dict[str, Any] | None = None
    previous: list[list[float]] | None = None
    """The last VPT'd arm in B (the demonstrator's lengths), for continuity."""
    q: list[float] | None = None
    """The last (smoothed) joint targets [rad]."""
    sequence: int | None = None
    smm: dict[str, Any] | None = None
    free_smm: dict[str, Any] | None = None


class ImitatorFrame(TickFrame):
    left: EyeImage | None = port(EYE_KEYS["left"])
    joints: JointState | None = port(JOINTS_KEY)


@register
class Imitator(Actor):
    name = "imitator"
    inputs = {GESTURE_CUE_KEY: "on_cue", MODEL_KEY: "on_model"}
    Frame = ImitatorFrame
    State = ImitatorState
    state: ImitatorState
    outputs = (IMITATION_KEY, command_key("imitator"))
    Config = ImitatorConfig
    checkpoint_on = "clock"

    def __init__(self, config: ImitatorConfig | None = None) -> None:
        super().__init__(config)
        self.config: ImitatorConfig
        self._view = ViewConfig(upper_arm=self.config.demo_links_m[0], forearm=self.config.demo_links_m[1])
        self._smm: SequentialSMM | None = None
        self._free: FreeElbowSMM | None = None
        self._net: skin_net.SkinNet | None = None

    # ------------------------------------------------------------------------------------------ events

    def on_start(self) -> Outputs:
        pan, tilt, verge = self.config.look_at
        return [(command_key(self.name), MotorCommand(names=list(HEAD), values=[pan, tilt, verge, verge]))]

    def on_model(self, msg: ModelMessage) -> Outputs:
        if msg.map == "full_arm_smm":
            self.state.smm, self._smm = json.loads(msg.params_json), None
        elif msg.map == "free_elbow_smm":
            self.state.free_smm, self._free = json.loads(msg.params_json), None
        return None

    def on_cue(self, msg: GestureCue) -> Outputs:
        st = self.state
        if msg.event == GestureEvent.AWAY:
            st.phase, st.settle, st.bg_count = ImitationPhase.BACKGROUND, self.config.settle_frames, 0
        elif msg.event == GestureEvent.START:
            st.sequence, st.previous, st.tracker = msg.sequence, None, None
            if st.phase in (ImitationPhase.READY, ImitationPhase.IMITATING):
                st.phase = ImitationPhase.IMITATING
            else:
                log.warning("imitator: gesture %d starts before the background is learned; not imitating it",
                            msg.sequence)
        elif st.sequence == msg.sequence:
            st.sequence = None
            if st.phase == ImitationPhase.IMITATING:
                st.phase = ImitationPhase.READY
        return None

    # ------------------------------------------------------------------------------------------ frames

    def on_clock(self, tick: int, frame: TickFrame) -> Outputs:
        assert isinstance(frame, ImitatorFrame)
        st = self.state
        if frame.left is None or st.phase in (ImitationPhase.WAITING, ImitationPhase.READY):
            return None
        rgb = frame.left.rgb.to_numpy()
        if st.phase == ImitationPhase.BACKGROUND:
            return self._learn_background(tick, rgb)
        return self._imitate(tick, frame.left, rgb, frame.joints)

    def _state(self, tick: int, **kw: Any) -> tuple[str, Message]:
        return IMITATION_KEY, ImitationState(tick=tick, phase=self.state.phase, vpt=self.config.vpt,
                                             sequence=self.state.sequence, **kw)

    def _learn_background(self, tick: int, rgb: np.ndarray) -> Outputs:
        st = self.state
        if st.settle > 0:
            st.settle -= 1
            return None
        b = self._background()
        if b is None or b.shape[:2] != rgb.shape[:2]:
            b = background.new_state((*rgb.shape[:2], 2))
        b = background.update(b, background.normalise_by_blue(rgb))
        st.bg_count, st.bg_mean, st.bg_m2 = b.count, np.asarray(b.mean), np.asarray(b.m2)
        if b.count >= self.config.background_frames:
            st.phase = ImitationPhase.READY
        return [self._state(tick)]

    def _background(self) -> background.BackgroundState | None:
        st = self.state
        if st.bg_count == 0:
            return None
        return background.BackgroundState(count=st.bg_count, mean=st.bg_mean, m2=st.bg_m2)

    def _imitate(self, tick: int, left: EyeImage, rgb: np.ndarray, joints: JointState | None) -> Outputs:
        st, c = self.state, self.config
        b = self._background()
        net = self._skin_net(rgb)
        if b is None or net is None:
            return [self._state(tick, missing="no skin model" if net is None else "no background")]
        tracker = skin_net.HandTracker.from_state(st.tracker) if st.tracker is not None else skin_net.HandTracker()
        fg = 1.0 - background.background_probability(b, background.normalise_by_blue(rgb))
        obs = observe(rgb, fg, net, tracker, self._view)
        st.tracker = tracker.state
        if isinstance(obs, Missing):
            return [self._state(tick, missing=obs.value)]
        points = np.array([obs.shoulder_right, obs.shoulder_left, obs.hip, obs.elbow,
                           obs.wrist if obs.wrist is not None else obs.hand], np.float64)
        if c.vpt == VptKind.THREE_D:
            arm = self._vpt_3d(obs, left, joints)
            if arm is None:
                return [self._state(tick, missing="no posture fits", image_points=NDArray.from_numpy(points),
                                    scale=obs.s)]
            q = self._targets_3d(arm)
        else:
            ratio = sum(c.robot_links_m) / sum(c.demo_links_m)
            wrist = gesture_imitation.wrist_2d(np.asarray(obs.hand), np.asarray(obs.shoulder_right), obs.s, ratio,
                                               c.plane_x_m, c.mirror)
            arm = np.array([np.zeros(3), np.full(3, np.nan), wrist])
            q = self._targets_2d(wrist)
        out = []
        command = None
        if q is not None:
            q = gesture_imitation.Smoothing(c.smoothing).step(None if st.q is None else np.asarray(st.q), q)
            st.q = [float(x) for x in q]
            command = dict(zip(c.arm_joints, st.q, strict=True))
            out.append((command_key(self.name), MotorCommand(names=list(c.arm_joints), values=st.q)))
        out.insert(0, self._state(tick, image_points=NDArray.from_numpy(points), scale=obs.s,
                                  points_robot=NDArray.from_numpy(arm), command=command))
        return out

    def _skin_net(self, rgb: np.ndarray) -> skin_net.SkinNet | None:
        st = self.state
        if self._net is None and st.skin is not None:
            self._net = skin_net.SkinNet.from_dict(st.skin)
        if self._net is None:
            model = skin.fit_skin_model(rgb, seed=self.config.seed)
            if model is None:
                return None
            label = skin.skin_mask(rgb, model) > 0
            if label.sum() < 20:
                return None
            self._net = skin_net.train_skin_net(rgb, label, seed=self.config.seed)
            st.skin = self._net.to_dict()
        return self._net

    def _vpt_3d(self, obs: DemonstratorPoints, left: EyeImage, joints: JointState | None) -> np.ndarray | None:
        st, c = self.state, self.config
        if obs.wrist is None or joints is None:
            return None  # a predicted hand has no wrist; no head angles, no vertical
        q = dict(zip(joints.names, joints.q.to_numpy().tolist(), strict=True))
        if any(h not in q for h in HEAD[:3]):
            return None
        up = up_in_eye(q["head_pan"], q["head_tilt"], q["eye_left_verge"], "left")
        cam = vpt.PinholeCamera(f=left.fy, cx=left.cx, cy=left.cy)
        rest = np.asarray(c.rest_posture, np.float64)

        def to_rest(m_b: np.ndarray) -> float:
            return float(np.linalg.norm(m_b - rest, axis=1).sum())

        res = vpt.vpt_3d(obs.arm(to_wrist=True), obs.shoulder_right, obs.shoulder_left, obs.hip,
                         np.asarray(c.demo_links_m), c.shoulder_width_m, c.torso_height_m,
                         np.asarray(c.robot_links_m), s=obs.s, up_cam=up, camera=cam,
                         previous=rest if st.previous is None else np.asarray(st.previous), cost=to_rest,
                         prior_weight=c.prior_weight,
                         in_volume=vpt.WorkingVolume(lo=(-c.behind_m, -np.inf, -np.inf)))
        if res is None:
            return None
        st.previous = res.points_B.tolist()
        return res.points_robot

    def _targets_3d(self, arm: np.ndarray) -> np.ndarray | None:
        if self._smm is None and self.state.smm is not None:
            self._smm = SequentialSMM.from_dict(self.state.smm["smm"])
        return None if self._smm is None else gesture_imitation.targets_3d(self._smm, arm)

    def _targets_2d(self, wrist: np.ndarray) -> np.ndarray | None:
        if self._free is None and self.state.free_smm is not None:
            self._free = FreeElbowSMM.from_dict(self.state.free_smm["smm"])
        if self._free is None:
            return None
        c = self.config
        return gesture_imitation.targets_2d(self._free, wrist, np.asarray(c.joint_lower), np.asarray(c.joint_upper))
