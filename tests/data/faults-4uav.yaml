# A test-only, shorter paper scene for the fault-injection flights (tests/test_sim_faults_e2e.py,
# tests/test_sim_partition.py): the paper's layout at about 0.6 scale (one threat between start and
# target, a channel beside each side), so that a whole-swarm flight with faults takes half the wall
# time of mission_configs/paper-4uav.yaml. Same d_s, speed, altitude and agent settings.
mission: faults-4uav
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
cruise: {altitude_m: 30.0, speed_m_s: 10.0}
safe_distance_m: 20.0
threats:
  - {name: radar, center: [420.0, 0.0], radius_m: 120.0, value: 1.0}
channels:
  - {name: top, gate: [[420.0, 120.0], [420.0, 320.0]], value: 1.0}
  - {name: bottom, gate: [[420.0, -120.0], [420.0, -320.0]], value: 1.0}
start_area: {center: [0.0, 0.0], radius_m: 60.0}
target_area: {center: [840.0, 0.0], radius_m: 60.0}
geofence:
  polygon: [[-150.0, -420.0], [990.0, -420.0], [990.0, 420.0], [-150.0, 420.0]]
  max_altitude_m: 120.0
  min_altitude_m: 0.0
allocation: {energy_coefficient: 4.0e-3, iterations: 1000, seed: 0}
planner: {particles: 50, iterations: 200, waypoints: 6, variant: know-pso, polish: true}
agent:
  lease_s: 1.0
  state_rate_hz: 5.0
  min_fleet: 4
  launch_wait_s: 60.0
  debounce_s: 0.2
  deviation_margin_m: 15.0
  on_shutdown: continue
  vehicle_max_speed_m_s: 12.0
  acceptance_radius_m: 2.0
fleet:
  - {id: uav1, start: [0.0, 45.0]}
  - {id: uav2, start: [0.0, 15.0]}
  - {id: uav3, start: [0.0, -15.0]}
  - {id: uav4, start: [0.0, -45.0]}
