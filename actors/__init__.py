"""Built-in actors. Importing this package registers every implementation by name."""

from actors import arm_learner, babbler, body, demo, evaluator, eyes, reacher, recorder  # noqa: F401
