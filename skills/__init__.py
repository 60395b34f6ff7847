"""Pure algorithms shared by actors: numpy only, no transport, viewer or simulator."""
