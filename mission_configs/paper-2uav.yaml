# yaml-language-server: $schema=mission.schema.json
# The paper's 2-UAV scene (Figure 5, Table 1): two UAVs fly 1.4 km east past one threat circle,
# one through the top channel and one through the bottom one.
#
# Conventions: positions are [east, north] in metres from `origin` (local ENU); altitudes are
# metres above the origin; every key carries its unit in its name (_m, _s, _m_s, _hz).
# Check this file with `swarmplan validate mission_configs/paper-2uav.yaml`; see what the swarm
# will do with `swarmplan plan mission_configs/paper-2uav.yaml --png plan.png`.
# Editors: `swarmplan schema --out mission.schema.json` gives completion and checking.

# Mission name: lower-case letters, digits, '-' and '_'. It is also the Zenoh namespace, so two
# swarms with different names never talk to each other.
mission: paper-2uav

# The geodetic point that ENU (0, 0) stands for: PX4 SITL's default home (WGS-84 degrees,
# altitude above mean sea level in metres).
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}

# Every trajectory is flown at this altitude above the origin [m] and ground speed [m/s].
cruise: {altitude_m: 30.0, speed_m_s: 8.0}

# d_s: no two UAVs may ever be closer than this [m] (3-D, at every instant of the plan).
safe_distance_m: 20.0

# Keep-out circles (vertical cylinders). `value` is the threat value; generated channels take it.
threats:
  - {name: radar, center: [700.0, 0.0], radius_m: 200.0, value: 1.0}

# The ways past the threats. A channel is the gate segment a UAV's path must cross, from the
# threat's edge outward, and its value w_j in the allocation (eq. 1 of the paper). Leave
# `channels` out to have two generated per threat (1.5 radii long, beside each side, across the
# start->target direction): with one threat they are called "top" and "bottom".
channels:
  - {name: top, gate: [[700.0, 200.0], [700.0, 500.0]], value: 1.0}
  - {name: bottom, gate: [[700.0, -200.0], [700.0, -500.0]], value: 1.0}

# Where the fleet starts (every fleet start must lie inside) and where it goes. Each UAV gets its
# own target slot in the target area; slots are 1.5 x safe_distance_m apart.
start_area: {center: [0.0, 0.0], radius_m: 60.0}
target_area: {center: [1400.0, 0.0], radius_m: 60.0}

# Where the swarm may fly: a polygon (vertices in order, not closed) and an altitude band [m].
geofence:
  polygon: [[-150.0, -600.0], [1550.0, -600.0], [1550.0, 600.0], [-150.0, 600.0]]
  max_altitude_m: 120.0
  min_altitude_m: 0.0

# Channel allocation by MCTS. Capacity e_ij = min(1, 1 / (energy_coefficient * d_ij)), d_ij the
# distance [m] from UAV i to the midpoint of channel j's gate; energy_coefficient is in 1/m.
# About 4e-3 gives e ~ 0.3 here, which splits the fleet evenly over the channels as in the paper.
# Every agent uses the same seed in a planning round, so they all agree.
allocation: {energy_coefficient: 4.0e-3, iterations: 1000, seed: 0}

# Trajectory planning by Know-PSO: swarm size, iterations, interior waypoints between start and
# target, variant (know-pso or pso), and a local polish of the best particle.
planner: {particles: 50, iterations: 200, waypoints: 6, variant: know-pso, polish: true}

# The onboard agent.
agent:
  lease_s: 1.0               # a silent peer counts as lost after this long [s]
  state_rate_hz: 5.0         # how often each agent publishes its state [Hz]
  min_fleet: 2               # launch with at least this many UAVs once launch_wait_s has passed
  launch_wait_s: 60.0        # how long to wait for the whole fleet [s]
  debounce_s: 0.2            # membership changes this close together form one epoch [s]
  deviation_margin_m: 15.0   # off or behind the plan by more than this: replan [m]
  on_shutdown: continue      # when the agent stops, the vehicle: continue | hold | rtl
  vehicle_max_speed_m_s: 12.0  # the vehicle's top speed (PX4 MPC_XY_VEL_MAX) [m/s]
  acceptance_radius_m: 2.0   # a waypoint counts as reached within this distance [m]

# The UAVs, for `plan` and `sim` (a real UAV takes its start from GPS). Ids: letters, digits,
# '-' and '_'. Planning priority follows the ids in natural order (uav2 before uav10).
fleet:
  - {id: uav1, start: [0.0, 20.0]}
  - {id: uav2, start: [0.0, -20.0]}
