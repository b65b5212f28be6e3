# expect: start_area: circle at [520, 0] r 60 m overlaps threat 'radar' (centre [700, 0], r 200 m) by 80.0 m; move it away, or shrink start_area.radius_m or threats[0].radius_m
# why: start area overlaps the threat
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
  center: [520.0, 0.0]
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
  start: [0.0, -15.0]
- id: uav4
  start: [0.0, -45.0]
