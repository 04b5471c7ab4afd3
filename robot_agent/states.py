"""The controller's states (the paper's Fig. 1B, plus ``lost``, ``dead`` and ``immobile``) and the
groups the traffic rules ask about; a robot's state is what its Peer messages share."""

from __future__ import annotations

from robot_agent.traffic import IMMOBILE

LEAVE_ZONE = "leave_zone"
TO_FACE = "to_face"
EXCAVATE = "excavate"
RETURN = "return"
DEPOSIT = "deposit"
RECHARGE = "recharge"
MAINTENANCE = "maintenance"
WAIT_OPERATOR = "wait_operator"
LOST = "lost"
DEAD = "dead"
#: IMMOBILE (robot_agent.traffic) is reported instead of a travelling state by a robot whose
#: wheels no longer move it (robot_agent.drive_watch): the others pass it as an obstacle
MOVING = (LEAVE_ZONE, TO_FACE, RETURN, LOST)  # the states in which a robot drives somewhere
STATES = (
    LEAVE_ZONE,
    TO_FACE,
    EXCAVATE,
    RETURN,
    DEPOSIT,
    RECHARGE,
    MAINTENANCE,
    WAIT_OPERATOR,
    LOST,
    DEAD,
    IMMOBILE,
)
HOMEWARD = (RETURN, LOST)  # states of a robot on its way back to the zone
#: robots the spacing rule does not follow: those coming towards it, and obstacles it passes
PASSED = (RETURN, LOST, DEAD, IMMOBILE, WAIT_OPERATOR)
#: robots that will not come and extend the comm chain of a robot held by it
STANDING = (DEAD, IMMOBILE, WAIT_OPERATOR)
AISLE_USERS = (RETURN, LOST, LEAVE_ZONE)  # robots on their way through the zone's aisle
#: robots standing in the zone (in its aisle when they stopped short of their slot to charge)
ZONE_PARKED = (DEPOSIT, RECHARGE, MAINTENANCE, WAIT_OPERATOR)
