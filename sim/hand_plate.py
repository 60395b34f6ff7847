"""The servo target of thesis Fig. 2.10: four white points on a black plate fixed on the back of the hand.

Section 2.4.4: "we have used a simple white-points-on-black-board target". The plate is visual only (no
collision, no mass: it does not change the arm's dynamics) and rigidly attached to the ``palm`` link: a
kinematic SAPIEN entity that :meth:`HandPlate.follow` puts at ``T_world_palm @ T_palm_plate`` before every
picture (the rendering needs nothing else). It exists only when :class:`sim.body_sim.BodySimConfig` asks for it
(``hand_plate = true``): it covers the green hand marker, which the stage-1 eyes follow.

Geometry, in the palm frame (+x the back of the hand, +y towards the fingers, +z the thumb side; see
sim/README.md): the plate's centre at :data:`PLATE_CENTRE`, its normal +x, its size :data:`PLATE_HALF_SIZE`
(2 * (y, z) = 100 x 80 mm, 4 mm thick: larger than the palm, so that it fills enough pixels at the 40 cm where the
arm can hold it facing an eye); the points are discs of radius :data:`POINT_RADIUS` (6 mm) on the outer face at
the corners of a 64 x 40 mm rectangle (:data:`POINTS_PALM`). A rectangle, not a square, so that the orientation
from the second-order moments (a square's are isotropic) is defined.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import sapien

PLATE_CENTRE: tuple[float, float, float] = (0.036, 0.05, 0.0)
"""Centre of the plate in the palm frame [m]: just outside the green marker (whose top is at x = 30.5 mm)."""
PLATE_HALF_SIZE: tuple[float, float, float] = (0.002, 0.05, 0.04)
"""Half extents [m] along palm x (thickness), y, z."""
POINT_RADIUS: float = 0.006
"""Radius of each white disc [m]."""
POINTS_PALM: np.ndarray = np.array(
    [[PLATE_CENTRE[0] + PLATE_HALF_SIZE[0] + 0.0005, PLATE_CENTRE[1] + dy, PLATE_CENTRE[2] + dz]
     for dy in (-0.032, 0.032) for dz in (-0.02, 0.02)])
"""(4, 3) the discs' centres in the palm frame [m] (on the plate's outer face, half a millimetre proud)."""
PLATE_COLOR = (0.02, 0.02, 0.02, 1.0)
POINT_COLOR = (1.0, 1.0, 1.0, 1.0)


def _material(rgba: tuple[float, ...]) -> Any:
    import sapien

    mat = sapien.render.RenderMaterial(base_color=list(rgba))
    mat.roughness, mat.metallic = 0.9, 0.0
    # The points also glow a little, so that they stay white whichever way the plate faces the light.
    if rgba[0] > 0.5:
        mat.emission = [0.6, 0.6, 0.6, 1.0]
    return mat


class HandPlate:
    """The plate entity and its fixed offset from the palm."""

    def __init__(self, scene: sapien.Scene) -> None:
        import sapien

        b = scene.create_actor_builder()
        b.add_box_visual(pose=sapien.Pose(list(PLATE_CENTRE)), half_size=list(PLATE_HALF_SIZE),
                         material=_material(PLATE_COLOR))
        # A cylinder lies along its pose's x: here the plate's normal.
        for p in POINTS_PALM:
            b.add_cylinder_visual(pose=sapien.Pose(list(p)), radius=POINT_RADIUS, half_length=0.0006,
                                  material=_material(POINT_COLOR))
        self.entity = b.build_kinematic(name="hand_plate")

    def follow(self, T_world_palm: sapien.Pose) -> None:
        """Put the plate where the palm is (its shapes carry the palm-frame offsets)."""
        self.entity.set_pose(T_world_palm)


def points_world(T_world_palm: np.ndarray) -> np.ndarray:
    """(4, 3) world positions [m] of the discs for the palm's world pose ``T_world_palm`` (4 x 4): for tests and
    evaluation only."""
    return (T_world_palm[:3, :3] @ POINTS_PALM.T).T + T_world_palm[:3, 3]
