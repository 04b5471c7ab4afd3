"""swarm-twin: the contract (``twin.protocol``), the world (``twin.world``), the experiments
(``twin.experiments``) and the command line with the processes it starts (``twin.launch``).

The world is the only holder of ground truth. Agents (``robot_agent``) see only the sensor frames
it publishes; see ``twin.protocol.wire`` for the protocol and docs/architecture.md for the layers.
"""

__version__ = "0.1.0"
