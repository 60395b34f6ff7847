"""Placeholder replaced by the recorder implementation."""
