# layout 30 of 200 around missions/crowded.yaml (layout seed 0), as
# `mocapnav campaign missions/crowded.yaml --layouts 200` writes it. On 630bbfa its seed 0
# was landed by a false heading_mismatch: the heading check judged the command before the
# watchdog envelope bounded it (tests/runtime/test_failsafes.py flies it).
name: crowded-layout_030
waypoints:
- {x_m: 0.0, y_m: -1.6, z_m: 1.0, yaw_deg: 90.0, hold_s: 0.5}
- {x_m: 0.0, y_m: 1.6, z_m: 1.0, hold_s: 0.5}
- {x_m: 0.0, y_m: 1.6, z_m: 1.0, yaw_deg: -90.0, hold_s: 0.5}
- {x_m: 0.0, y_m: -1.6, z_m: 1.0, hold_s: 0.5}
tolerance: {position_m: 0.2, yaw_deg: 8.6}
on_finish: land
timeout_s: 120.0
obstacles:
- name: box1
  size_m: [0.4, 0.4]
  x_m: 0.514
  y_m: 0.934
  yaw_deg: 31.235
- name: box2
  size_m: [0.4, 0.4]
  x_m: 0.573
  y_m: -0.566
  yaw_deg: 15.699
- name: box3
  size_m: [0.4, 0.4]
  x_m: -0.685
  y_m: 1.077
  yaw_deg: 52.177
- name: walker1
  size_m: [0.4, 0.4]
  path_m:
  - [-1.2, 0.08]
  - [1.2, 0.08]
  speed_mps: 0.269
sim:
  start: {x_m: 0.0, y_m: -1.6, z_m: 0.0, yaw_deg: 90.0}
