"""The developmental supervisor: router, actor processes, stage machine, swaps, and the CLI."""
