"""Built-in actors. Importing this package registers every implementation by name."""

from actors import demo, recorder  # noqa: F401
