"""Import every domain module so that all keys are declared in :data:`schemas.registry.KEYS`."""

from schemas import (  # noqa: F401
    body,
    demo,
    grasp,
    imitation,
    learning,
    metrics,
    program,
    recognition,
    runtime,
    servo,
    supervisor,
    truth,
    vision,
    world,
)
