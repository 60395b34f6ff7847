"""Built-in actors. Importing this package registers every implementation by name."""

from actors import body, demo, eyes, recorder  # noqa: F401
