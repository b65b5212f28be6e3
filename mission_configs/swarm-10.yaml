# yaml-language-server: $schema=mission.schema.json
# Ten UAVs past one threat.
# The paper's geometry (one threat of 200 m radius halfway along 1.4 km) scaled up: the channels
# are generated from the threat (no `channels` key), and the allocation spreads the fleet over
# both sides. Use it to see how planning time and separation behave with a large swarm.
#
# Positions are [east, north] in metres from `origin`; altitudes in metres above the origin.
# Annotated key by key in paper-4uav.yaml; `swarmplan validate` checks this file.

mission: swarm-10                                      # name and Zenoh namespace
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}     # PX4 SITL home; WGS-84 deg, AMSL m
cruise: {altitude_m: 30.0, speed_m_s: 8.0}             # [m] above origin, [m/s]
safe_distance_m: 20.0                                   # d_s between any two UAVs [m]

threats:                                                # keep-out circles
  - {name: radar, center: [700.0, 0.0], radius_m: 200.0, value: 1.0}

# No `channels`: two are generated, "top" and "bottom", each a gate from the threat's edge
# 1.5 radii outward (300 m), across the direction of travel.

start_area: {center: [0.0, 0.0], radius_m: 100.0}       # every fleet start lies inside
target_area: {center: [1400.0, 0.0], radius_m: 100.0}   # target slots 2 (d_s + margin/2) + 2 m apart (1.5 d_s if they do not fit)

geofence:                                               # polygon [m], altitude band [m]
  polygon: [[-250.0, -650.0], [1650.0, -650.0], [1650.0, 650.0], [-250.0, 650.0]]
  max_altitude_m: 120.0

allocation: {energy_coefficient: 4.0e-3, iterations: 2000, seed: 0}   # alpha [1/m], MCTS
planner: {particles: 50, iterations: 200, waypoints: 6, variant: know-pso, polish: true}
agent:
  min_fleet: 8          # launch with this many once launch_wait_s has passed
  launch_wait_s: 90.0        # [s]
  on_shutdown: continue      # continue | hold | rtl

# 10 UAVs on a 40 m grid; ids and starts [east, north] [m]. Planning priority follows the ids
# (uav2 before uav10), so they are numbered from the front (east, towards the target): a
# leader planned first then never has to pass a follower still hovering at its start, and
# the followers wait their turn.
fleet:
  - {id: uav1, start: [80.0, 20.0]}
  - {id: uav2, start: [40.0, 20.0]}
  - {id: uav3, start: [0.0, 20.0]}
  - {id: uav4, start: [-40.0, 20.0]}
  - {id: uav5, start: [-80.0, 20.0]}
  - {id: uav6, start: [80.0, -20.0]}
  - {id: uav7, start: [40.0, -20.0]}
  - {id: uav8, start: [0.0, -20.0]}
  - {id: uav9, start: [-40.0, -20.0]}
  - {id: uav10, start: [-80.0, -20.0]}
