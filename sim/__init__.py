"""The SAPIEN simulation of the robot Baltazar (the body actor builds on it)."""
