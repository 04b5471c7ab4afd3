"""Benchmarks: ratios (simulated seconds per wall second, variant against variant), never limits."""
