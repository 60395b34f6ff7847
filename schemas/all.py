"""Import every domain module so that all keys are declared in :data:`schemas.registry.KEYS`."""

from schemas import body, demo, grasp, learning, metrics, runtime, servo, supervisor, truth, vision, world  # noqa: F401
