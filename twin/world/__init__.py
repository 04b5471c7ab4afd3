"""The world: the only holder of ground truth (physics, soil, sensing, degradation, metrics).

world (the pure core, with its own world_state()), sensing, degradation, metrics, stalls, and
node: the shell that puts a World on the bus.
"""
