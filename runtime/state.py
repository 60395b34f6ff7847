"""Typed actor state: what an actor has learned, as one pydantic model the host checkpoints and hands over.

An actor declares ``State = MyState`` (a subclass of :class:`ActorState`) and keeps everything it must not
lose in ``self.state``. The host writes it after every lockstep tick (or every handled message, for
event-driven actors) with :mod:`runtime.checkpoint` (arrays as raw ``.npz`` entries), restores it on restart,
and hands it to the successor on a swap: no actor writes its own ``state_dict``/``load_state_dict``.

Fields may be numpy arrays (:data:`Array`: lists are converted on load), nested models, and plain JSON
values. The model is mutable (an actor updates its state in place) and strict about unknown fields, so a
checkpoint of another shape is refused loudly rather than half loaded.
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict


def _as_array(v: Any) -> np.ndarray:
    return v if isinstance(v, np.ndarray) else np.asarray(v)


Array = Annotated[np.ndarray, BeforeValidator(_as_array)]
"""A numpy array field (any dtype and shape); stored as a raw ``.npz`` entry."""


class ActorState(BaseModel):
    """Base of every actor's ``State``."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True, validate_assignment=False)

    def tree(self) -> dict[str, Any]:
        """The checkpoint tree (arrays stay arrays)."""
        return self.model_dump(mode="python")

    @classmethod
    def from_tree(cls, tree: dict[str, Any]) -> ActorState:
        return cls.model_validate(tree)


def new_rng_state(seed: int) -> dict[str, Any]:
    """The state of a fresh ``np.random.default_rng(seed)`` (PCG64), for a State field."""
    return np.random.default_rng(seed).bit_generator.state


class RngScope:
    """``with RngScope(state, "rng") as rng:`` draws from the generator kept in ``state.rng`` and writes its new
    state back, so the draws survive a checkpoint exactly."""

    def __init__(self, owner: BaseModel, attr: str = "rng") -> None:
        self.owner, self.attr = owner, attr

    def __enter__(self) -> np.random.Generator:
        self.gen = np.random.Generator(np.random.PCG64())
        self.gen.bit_generator.state = getattr(self.owner, self.attr)
        return self.gen

    def __exit__(self, *exc: object) -> None:
        setattr(self.owner, self.attr, self.gen.bit_generator.state)
