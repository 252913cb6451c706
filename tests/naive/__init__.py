"""Slow, obviously correct reference implementations, one module per area (style 7)."""
