"""Every fixed number of the model, with the sentence of the paper or MODEL_NOTES it comes from.

Units are SI unless the name says otherwise. Power is in units of one battery capacity P0
(P0 = 1, so ``0.02`` per second is 2 % of a battery per second). Masses are in units of the
robot's own mass M_R (M_R = 1), so a payload is the load fraction ``M_L / M_R`` in [0, 1].

World and agents both import this module: it holds published design constants, never state.
"""

from __future__ import annotations

import math

#: Raised whenever the model's behaviour changes (a run's results for the same config and seed
#: differ): it enters every run's digest, so stored runs of an older model are never resumed.
#: 2: issue 11's calibration, traffic rules, chain rule and thresholds.
#: 3: issue 11: traffic round dead robots (passages, barred corridor, zone routes).
#: 4: issue 11: a robot whose wheels no longer move it says so and is passed as an obstacle.
#: 5: issue 11: the last wait-for cycles at the mouth and passages; zone routes replanned when
#:    blocked; a robot trapped among dead robots waits for a person (counted: ``stranded``).
#: 6: issue 11: a robot parked in the aisle goes before those waiting outside a one-way mouth
#:    (they wait for it, ``_waits_at_mouth``): no wait-for cycle between them.
#: 7: issue 11: a robot whose own draw says its slot is out of reach charges at the zone aisle's
#:    nearest place first (robot_agent.home_reserve); the others wait at the mouth for it.
#: 8: issue 11: the trap rule counts only attempts made on wheels that move the robot, and a new
#:    task begins a new row of them (a robot home on failing wheels was held as trapped at once).
#: 9: issue 11: a fix only over a link that works both ways (``RunConfig.fix_links = "two_way"``
#:    the default): a robot whose emitter has faded loses its fix, as in the paper.
#: 10: issue 11: a state of the sensing array is the mean of 10 handshakes, one per control step
#:    (``RunConfig.handshake_states = "averaged"`` the default), and a robot turns back to its
#:    slot for one coming home only on a way clear of other robots' bodies (a way through one
#:    made a wait-for cycle in the zone's aisle: the deadlock of model version 9).
MODEL_VERSION = 10

# --- clocks -----------------------------------------------------------------------------------
#: "Each robot controller updates at a rate of 100Hz." One world step is one control step.
DT = 0.01
CONTROL_HZ = 100
#: "Every state recorded into the array is averaged over 10 -- i.e. states are recorded at 10Hz."
RECORD_EVERY = 10
#: Peer state is shared at the recording rate (10 Hz); see docs/model.md "peer messages".
PEER_EVERY = 10
#: "each faulty subsystem's dc += 0.01 with probability 0.15 per second": evaluated once a second.
DEGRADE_EVERY = CONTROL_HZ

# --- TurtleBot3 Burger --------------------------------------------------------------------------
ROBOT_RADIUS = 0.105  # MODEL_NOTES: "radius about 0.105 m"
WHEEL_BASE = 0.16  # MODEL_NOTES: "wheel base 0.16 m"
V_MAX = 0.22  # symbol table: "Maximum linear velocity of TurtleBot3 wheel, 0.22 m/s"
#: Calibrated (docs/model.md, "Calibration"): the speed robots drive at, as a share of V_MAX. The
#: paper gives only the maximum; 0.3 makes an ideal robot recharge once in 15 minutes ("an
#: average robot operating in ideal conditions only needs to replenish its power once in 15
#: minutes of simulated time") with the tunnel's deepest point at 1.6 m ("excavated tunnel depth
#: only ever reaching a maximum 1.6m"), measured on ideal runs, seeds 0-9.
CRUISE_FRACTION = 0.3
CRUISE_MPS = CRUISE_FRACTION * V_MAX
ROBOT_MASS_KG = 1.0  # pymunk body mass; the model's M_R is unitless (= 1)

# --- environment ---------------------------------------------------------------------------------
CORRIDOR_WIDTH = 0.8  # "a defined tunnel corridor (0.8m across)"
BLOCK_SIZE = 0.2  # "Soil is modelled as discrete blocks covering 0.2m x 0.2m of ground"
EXCAVATION_ZONE_START = 1.5  # "the tunnel corridor further than 1.5m from the charging zone"
SOIL_LENGTH = 5.0  # our choice: 25 columns x 4 rows = 100 blocks, far beyond a 15-min dig (1.6 m)
ZONE_DEPTH = 1.2  # our choice: the charging and maintenance zone, x in [-ZONE_DEPTH, 0]
ZONE_WIDTH = 2.0  # our choice: y in [-1, 1]
BEACON_XY = (0.0, 0.0)  # "Robots localise with respect to a known reference point at the entrance"
BEACON_ID = 0  # emitter id of the reference beacon in range-and-bearing readings

# --- sensing -------------------------------------------------------------------------------------
D_MAX = 2.5  # symbol table: "Maximum ultrasonic transmission range, 2.5m"
D_MIN = 0.5  # "a robot's sensing range can drop to a minimum of 0.5m"
RB_RANGE_ERROR = 0.10  # "localise other robots within 2.5 metres ... with a 10% margin of error"
RB_BEARING_ERROR_RAD = 0.10  # our reading of the 10 % margin for bearings (docs/model.md)
COMMS_RANGE = 50.0  # "share self-estimated state information with any other robot within 50m"
PROXIMITY_ANGLES_DEG = (-90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0)  # "at ±0, 30, 60, and 90°"
PROXIMITY_ANGLES = tuple(math.radians(a) for a in PROXIMITY_ANGLES_DEG)
PROXIMITY_RANGE = 1.0  # our choice: rays read up to 1 m from the body surface, 'inf' beyond
AVOID_DISTANCE = 0.5  # "collision avoidance for any object within 0.5m and ±90°"
CHAIN_DISTANCE = 2.0  # "each robot stays within 2m of its nearest neighbour with ... link"
SPACING_DISTANCE = 1.0  # "maintain a distance greater than 1m from any robot ... further along"
HEADING_NOISE_RAD = 0.01  # our choice: IMU heading noise (docs/model.md)
TOOL_REACH = 0.12  # our choice: the tool touches soil within 12 cm ahead of the body

# --- power (units of P0 per second) ----------------------------------------------------------
P0 = 1.0
WHEEL_POWER = 2.2e-3  # ΔP_{l,r} = (1 + load) p_{l,r} 2.2e-3 P0 + N(0, 2.2e-4 P0)
WHEEL_POWER_SIGMA = 2.2e-4
SENSING_POWER = 1.67e-4  # ΔP_s = 1.67e-4 P0 + N(0, 1.67e-5 P0)
SENSING_POWER_SIGMA = 1.67e-5
EXCAVATION_POWER = 0.02  # ΔP_E = p_E (0.02 P0 + N(0, 0.002 P0))
EXCAVATION_POWER_SIGMA = 0.002
RECHARGE_RATE = 0.10  # "we accelerate the rate of robot recharging to 10% per second"
LOW_BATTERY = 0.30  # "When ... its power drops below 30%, it will ... return"

# --- excavation ----------------------------------------------------------------------------------
EXCAVATION_RATE_MAX = 0.2  # ΔE_max = 0.2 M_R per second: one full load (one block) in 5 s
BLOCK_MASS = 1.0  # "each robot is assumed to be able to remove approximately its own volume"

# --- degradation ---------------------------------------------------------------------------------
DC_STEP = 0.01  # "will increase by an increment of 0.01 per second"
FAULT_RATE = 0.15  # "a fixed 15% probability ... per second"
COMBINED_RATE_RANGE = (0.01, 0.15)  # "a random probability (between 1% and 15% per second)"
DC_NOISE = 0.1  # n(dc) ~ N(0, 0.1 dc)

# --- PFDDR -----------------------------------------------------------------------------------
ARRAY_LENGTH = 50  # "Each array can contain up to 50 states"
MAINTENANCE_S = 5.0  # "Performing maintenance on a sensor/actuator takes 5 seconds"
#: "As a worst-case scenario, the system should therefore aim to detect degradation on
#: excavating and motor hardware before dc_E, dc_l,r > 0.3."
WORST_CASE_DC = 0.3
#: The longest trip home (docs/model.md, "Thresholds"): from the deepest face the paper reports
#: (1.5 m + 1.6 m, the robot's centre a body radius short of it) back to the mouth, then the zone's
#: route to the farthest home slot (aisle 0.15 m, across 0.8 m, in 0.25 m).
LONGEST_TRIP_HOME_M = EXCAVATION_ZONE_START + 1.6 - ROBOT_RADIUS + 0.15 + 0.8 + 0.25
#: Power thresholds sit at the model's draw for this dc: a robot flagged there reaches its slot
#: and is serviced before dc passes the worst case even when it degrades at the fastest rate the
#: paper publishes (0.01 with probability 0.15 per second): 0.3 - 0.0015 (4.1 m / 0.077 m/s + 5 s)
#: = 0.21. "Each constant is selected with respect to the equations given in Table 1 and the rates
#: of power consumption observed during experiments for dc < 0.3" (Fig. 3's caption).
THRESHOLD_DC = round(
    WORST_CASE_DC - DC_STEP * FAULT_RATE * (LONGEST_TRIP_HOME_M / CRUISE_MPS + MAINTENANCE_S), 2
)
WHEEL_ACTIVE_SHARE = 0.05  # a wheel commanded above 5 % of v_max counts as "in use"
#: A wheel delivering less than this share of the speed commanded moves its robot nowhere
#: useful: the paper's "cannot move" (robot_agent.drive_watch, twin.world.stalls)
IMMOBILE_SHARE = 0.2
LOADED_FRACTION = 0.5  # a payload of at least half a block counts as "carrying a payload"
FALSE_ALARM_DC = 0.05  # a detection with true dc below this is counted a false alarm

# --- run -----------------------------------------------------------------------------------------
RUN_DURATION = 900.0  # "15 minutes of simulated time"
N_ROBOTS = 5  # "a swarm of five robots"

SUBSYSTEMS = ("sensor", "motor", "excavation")
SCENARIOS = ("ideal", "sensor", "motor", "excavation", "combined")
