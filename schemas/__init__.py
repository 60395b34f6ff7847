"""Message schemas of Baltazar: frozen pydantic models, one module per domain.

Every message carries a :class:`~schemas.base.Header`; arrays travel as raw bytes with dtype and
shape (:class:`~schemas.base.NDArray`). Each domain module declares its key expressions next to its
schemas in :data:`schemas.registry.KEYS`.
"""

from schemas.base import Header, Message, NDArray
from schemas.registry import KEYS, KeyRegistry

__all__ = ["Header", "Message", "NDArray", "KEYS", "KeyRegistry"]
