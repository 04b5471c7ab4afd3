"""swarm-twin robot agent: localisation, PFDDR and the tunnelling controller of one robot.

The core (:class:`RobotAgent`) is pure; ``robot_agent.node`` wires it to the bus.
"""

from robot_agent.agent import AgentOutput, RobotAgent

__all__ = ["AgentOutput", "RobotAgent"]
