"""The live twin in the browser: a viser dashboard that reads only the bus.

- :mod:`dashboard.bus`: zenoh subscribers decoding into a thread-safe latest-state store.
- :mod:`dashboard.scene`: the scene, drawn batched.
- :mod:`dashboard.app`: the viser app (panels, maintenance operator, 10 Hz update loop).
"""
