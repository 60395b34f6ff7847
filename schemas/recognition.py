"""Recognition domain: grasp demonstrations and the robot's Bayesian grasp recognition (thesis sections 3.2.3-3.2.4).

* ``world/demonstrate`` (:class:`DemonstrationRequest`): the caregiver (the ``teacher`` actor) asks the demonstrator
  across the table to perform one scripted grasp. It is the world's message, like ``world/place``: the body applies
  it (:meth:`sim.body_sim.BodySim.demonstrate`); no learning actor reads it (it names the grasp).
* ``teacher/cue`` (:class:`DemonstrationCue`): what the robot is told about a demonstration: when it starts and
  ends, whether it is one to learn from (``train``: the teacher says which grasp it is, as the thesis' labelled
  training sequences) or one to recognise (``test``: no label).
* ``recogniser/posterior`` (:class:`GraspPosterior`): ``p(G | F_t..F_t-N, O)`` (eq. 3.1 with the naive temporal
  fusion) for every frame in which the demonstrator's hand was found; none when it was not (no guessing).
* ``recogniser/recognised`` (:class:`GraspRecognised`): the MAP grasp at the end of a demonstration.
* ``recogniser/likelihood`` (:class:`GraspLikelihoodModel`): the fitted ``p(F | G, O)``, its Gaussian kernels in
  feature space, after every fit (the recording draws them).
* ``recogniser/table`` is the experiment report (``experiment/report/table-3.2``), not declared here.
"""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from schemas.base import Frozen, Message, NDArray
from schemas.grasp import GraspType
from schemas.registry import KEYS


class DemoPhase(StrEnum):
    """What a demonstration is for: ``train`` (labelled, the likelihood learns from it), ``test`` (recognised) or
    ``mirror`` (the caregiver's mirror game: the demonstrator reaches for the object with its hand copying the
    robot's, and the robot learns its hand map from the other's hand labelled with its own motors)."""

    TRAIN = "train"
    TEST = "test"
    MIRROR = "mirror"


class CueEvent(StrEnum):
    START = "start"
    END = "end"


class DemonstrationRequest(Message):
    """One grasp demonstration (:class:`sim.demonstrator.grasp_demos.GraspDemoSpec` as a message): the demonstrator
    sits at ``azimuth_deg`` about the table centre (180: across the table, facing the robot), the caregiver puts
    ``object`` (a scene object) alone on the table (placement seed ``place_seed``), and the demonstrator grasps it
    with ``grasp``, its approach and hand orientation drawn from ``variation_seed``. ``mirror``: the caregiver's
    mirror game: the demonstrator's hand copies the robot's hand shape, whatever the script's grasp, while its arm
    reaches, lifts and puts the object down as in the script."""

    sequence: int = Field(ge=0)
    object: str
    grasp: GraspType
    azimuth_deg: float = Field(allow_inf_nan=False)
    place_seed: int = Field(ge=0, lt=2**31)
    variation_seed: int = Field(ge=0, lt=2**31)
    mirror: bool = False


class DemonstrationCue(Message):
    """The teacher's word on demonstration ``sequence``. ``grasp`` is the label of a ``train`` demonstration (None
    for ``test``: the robot must recognise it). ``view`` numbers the demonstrator's place (0..5) so that an
    experiment can split by viewpoint; the robot's recogniser does not use it to recognise. ``last``: no
    demonstration follows."""

    sequence: int = Field(ge=0)
    event: CueEvent
    phase: DemoPhase
    view: int = Field(ge=0)
    grasp: GraspType | None = None
    last: bool = False


class GraspPosterior(Message):
    """``p(G | F, O)`` after one frame of demonstration ``sequence`` (eq. 3.1, naive fusion of the last
    ``frames_fused`` frames in which the hand was seen). ``object``: the object the robot watches (its near-space id,
    a colour), None if unknown (uniform prior). ``features``: ``visual`` (PCA of the hand crop) or ``motor``
    (the visuo-motor map's hand motors)."""

    sequence: int = Field(ge=0)
    tick: int = Field(ge=0)
    object: str | None
    features: str
    posterior: dict[GraspType, float]
    frames_fused: int = Field(ge=1)
    feature: NDArray | None = Field(None, description="the frame's feature vector (D,) float64: what the likelihood "
                                                      "was evaluated at")
    crop: NDArray | None = Field(None, description="the segmented, scale-normalised hand crop (H x W uint8) that "
                                                   "gave this frame's features, for the recording")


class GraspRecognised(Message):
    """The MAP grasp of demonstration ``sequence`` at its end (None: the hand was never found; ``frames`` 0)."""

    sequence: int = Field(ge=0)
    object: str | None
    grasp: GraspType | None
    posterior: dict[GraspType, float]
    frames: int = Field(ge=0, description="frames with the hand found at the object")


class MixtureKernel(Frozen):
    """One Gaussian kernel of ``p(F | grasp, object)`` (``object`` None: the grasp's mixture pooled over objects):
    ``weight`` in (0, 1], ``mean`` (D,) and ``covariance`` (D, D) float64, in the units of the features."""

    object: str | None
    grasp: GraspType
    weight: float = Field(gt=0, le=1)
    mean: NDArray
    covariance: NDArray


class GraspLikelihoodModel(Message):
    """The likelihood ``p(F | G, O)`` (thesis 3.2.3) as fitted on ``trained_on`` labelled demonstrations: every
    kernel of every (grasp, object) mixture. ``features``: ``visual`` or ``motor``; ``feature_names`` name the D
    dimensions (the hand motors [rad], or the PCA components)."""

    features: str
    feature_names: list[str] = Field(min_length=1)
    trained_on: int = Field(ge=1)
    label: str = Field("", description="which fit: empty for the recogniser's own, else an experiment's protocol "
                                       "(table-3.2's columns: I, II, III, IV)")
    kernels: list[MixtureKernel] = Field(min_length=1)


DEMONSTRATE_KEY = KEYS.declare("world/demonstrate", DemonstrationRequest)
CUE_KEY = KEYS.declare("teacher/cue", DemonstrationCue)
POSTERIOR_KEY = KEYS.declare("recogniser/posterior", GraspPosterior)
RECOGNISED_KEY = KEYS.declare("recogniser/recognised", GraspRecognised)
LIKELIHOOD_KEY = KEYS.declare("recogniser/likelihood", GraspLikelihoodModel)
