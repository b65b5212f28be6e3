# yaml-language-server: $schema=mission.schema.json
# Three threats, three channels: two SAM sites side by side leave a top, a middle and a bottom
# channel; a radar further east sits right behind the middle channel's exit, so whoever takes the
# middle must also swing around it. Six UAVs.
#
# Positions are [east, north] in metres from `origin`; altitudes in metres above the origin.
# Annotated key by key in paper-4uav.yaml; `swarmplan validate` checks this file.

mission: three-threats                                  # name and Zenoh namespace
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}     # PX4 SITL home; WGS-84 deg, AMSL m
cruise: {altitude_m: 40.0, speed_m_s: 8.0}             # [m] above origin, [m/s]
safe_distance_m: 20.0                                   # d_s between any two UAVs [m]

threats:                                                # keep-out circles
  - {name: sam-north, center: [700.0, 300.0], radius_m: 150.0, value: 1.0}
  - {name: sam-south, center: [700.0, -300.0], radius_m: 150.0, value: 1.0}
  - {name: radar, center: [1100.0, 0.0], radius_m: 100.0, value: 1.0}

# Gates from a threat's edge outward, across the direction of travel (east). The middle gate
# spans the whole gap between the two SAM circles. `threat` names the threat a gate is beside
# (optional: the nearest one otherwise). `value` is w_j of eq. (1): the middle is worth less here
# because it is the risky one between two threats.
channels:
  - {name: top, gate: [[700.0, 450.0], [700.0, 700.0]], value: 1.0, threat: sam-north}
  - {name: middle, gate: [[700.0, 150.0], [700.0, -150.0]], value: 0.8, threat: sam-north}
  - {name: bottom, gate: [[700.0, -450.0], [700.0, -700.0]], value: 1.0, threat: sam-south}

start_area: {center: [0.0, 0.0], radius_m: 80.0}        # every fleet start lies inside
target_area: {center: [1500.0, 0.0], radius_m: 80.0}    # target slots 2 (d_s + margin/2) + 2 m apart (1.5 d_s if they do not fit)

geofence:                                               # polygon [m], altitude band [m]
  polygon: [[-150.0, -800.0], [1650.0, -800.0], [1650.0, 800.0], [-150.0, 800.0]]
  max_altitude_m: 120.0
  min_altitude_m: 10.0

allocation: {energy_coefficient: 4.0e-3, iterations: 2000, seed: 0}   # alpha [1/m], MCTS
planner: {particles: 50, iterations: 200, waypoints: 8, variant: know-pso, polish: true}
agent: {lease_s: 1.0, on_shutdown: continue}            # everything else at its default

fleet:                                                  # ids and starts [east, north] [m]
  - {id: uav1, start: [0.0, 60.0]}
  - {id: uav2, start: [0.0, 30.0]}
  - {id: uav3, start: [0.0, 0.0]}
  - {id: uav4, start: [30.0, -15.0]}
  - {id: uav5, start: [0.0, -30.0]}
  - {id: uav6, start: [0.0, -60.0]}
