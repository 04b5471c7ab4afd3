"""swarm-twin world process: physics, soil, sensing, power, degradation, maintenance, metrics.

The world is the only holder of ground truth. Agents (``robot_agent``) see only the sensor frames
it publishes; see ``twin.protocol.wire`` for the protocol.
"""

__version__ = "0.1.0"
