"""Import every domain module so that all keys are declared in :data:`schemas.registry.KEYS`."""

from schemas import demo, metrics, runtime, supervisor  # noqa: F401
