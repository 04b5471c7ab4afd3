"""A robot's fault detectors: pfddr (the paper's), reactive, trend, and factory (the one a run
asks for)."""
