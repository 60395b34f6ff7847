"""The demonstrator's hand: palm and finger dimensions (a human hand, scaled by ``hand_scale``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HandDims:
    """Hand geometry in the palm frame (x from the wrist toward the fingers, z out of the palm, y = z x x;
    the thumb is on +y for the left hand, -y for the right)."""

    palm_length: float
    palm_width: float
    palm_thickness: float
    finger_radius: float
    fingers: dict[str, tuple[float, ...]]  # segment lengths per finger, proximal first
    finger_y: dict[str, float]  # base offset toward the thumb side (times the side sign)
    thumb_base: tuple[float, float, float]
    thumb_angle: float  # in-palm angle of the thumb from the palm x axis

    @property
    def grasp_point(self) -> np.ndarray:
        """The point of the palm surface that reaches for things (palm frame)."""
        return np.array([0.55 * self.palm_length, 0.0, self.palm_thickness / 2])


def hand_dims(scale: float = 1.0) -> HandDims:
    k = scale
    return HandDims(
        palm_length=0.100 * k,
        palm_width=0.085 * k,
        palm_thickness=0.030 * k,
        finger_radius=0.0090 * k,
        fingers={
            "index": (0.045 * k, 0.027 * k, 0.022 * k),
            "middle": (0.050 * k, 0.050 * k),
            "ring": (0.046 * k, 0.046 * k),
            "little": (0.036 * k, 0.036 * k),
            "thumb": (0.045 * k, 0.034 * k, 0.030 * k),
        },
        finger_y={"index": 0.031 * k, "middle": 0.010 * k, "ring": -0.011 * k, "little": -0.030 * k},
        thumb_base=(0.022 * k, 0.032 * k, 0.004 * k),
        thumb_angle=0.9,
    )

