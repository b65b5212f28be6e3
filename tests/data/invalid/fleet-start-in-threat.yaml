# expect: fleet[2].start: [600, 0] is 100.0 m inside threat 'radar' (centre [700, 0], r 200 m); move it out of the threat
# why: a start inside a threat and outside the start area was reported only as outside the start area (tests/test_config.py checks both are named)
mission: bad-case
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
cruise: {altitude_m: 30.0, speed_m_s: 10.0}
safe_distance_m: 20.0
threats:
- name: radar
  center: [700.0, 0.0]
  radius_m: 200.0
channels:
- name: top
  gate:
  - [700.0, 200.0]
  - [700.0, 500.0]
- name: bottom
  gate:
  - [700.0, -200.0]
  - [700.0, -500.0]
start_area:
  center: [0.0, 0.0]
  radius_m: 60.0
target_area:
  center: [1400.0, 0.0]
  radius_m: 60.0
geofence:
  polygon:
  - [-150.0, -600.0]
  - [1550.0, -600.0]
  - [1550.0, 600.0]
  - [-150.0, 600.0]
  max_altitude_m: 120.0
fleet:
- id: uav1
  start: [0.0, 45.0]
- id: uav2
  start: [0.0, 15.0]
- id: uav3
  start: [600.0, 0.0]
- id: uav4
  start: [0.0, -45.0]
