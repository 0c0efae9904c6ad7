"""Backends: where sensor readings come from and motor powers go."""
