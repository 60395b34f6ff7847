"""The ``analytic`` servo: the baseline whose Jacobians come from a coarse kinematic model (thesis section 2.4.4).

The one servo implementation that uses a kinematic model, on purpose: the thesis compares its learned Jacobians with
the analytic ``J_i = L_si J_q`` (eq. 2.27) of a "coarsely calibrated" robot. The model and its errors are
:class:`sim.coarse_model.CoarseModel` (config ``model``: link lengths +-10 %, the camera turned 5 deg, the depth x
2, every joint's zero 3 deg off by default). It learns nothing (no exploration); it writes its Jacobians into the
shared state, so a swap to a learning implementation starts from them (the thesis' "Broyden initialised with the
analytic matrix").
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import Field

from actors.servo import Servo, ServoConfig
from runtime.registry import register
from schemas.body import EyeImage
from sim.coarse_model import CoarseModel, feature_jacobian
from skills import moments


class AnalyticServoConfig(ServoConfig):
    model: CoarseModel = Field(default_factory=CoarseModel)


@register
class AnalyticServo(Servo):
    """Jacobians from the coarse model at every iteration; nothing learned."""

    impl = "analytic"
    Config = AnalyticServoConfig
    learns_online: ClassVar[bool] = False
    learns_from_exploring: ClassVar[bool] = False

    def _learn(self, i: int, dq: np.ndarray, de: np.ndarray) -> None:
        return None

    def _jacobian(self, i: int, q: np.ndarray, points: np.ndarray, image: EyeImage) -> np.ndarray:
        c = self.config
        assert isinstance(c, AnalyticServoConfig)
        q_all = {**c.head, **dict(zip(c.joints, q.tolist(), strict=True))}
        J = feature_jacobian(moments.FEATURES[c.tasks[i]][0], points, (image.fx, image.fy, image.cx, image.cy),
                             q_all, c.joints, c.model, c.eye)
        self.state.J[i] = J
        return J
