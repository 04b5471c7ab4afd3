"""The contract between the world, the agents and the dashboard; imports nothing else of ours.

params (the paper's constants), config (a run's public rules), equations (the paper's formulas),
site (the site's layout), wire and wire_fields (the messages), transport (the one place that
configures zenoh).
"""
