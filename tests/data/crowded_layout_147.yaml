# layout 147 of 200 around missions/crowded.yaml (layout seed 0), as
# `mocapnav campaign missions/crowded.yaml --layouts 200` writes it. On 630bbfa its seed 0
# was landed by a false heading_mismatch: the heading check judged the command before the
# watchdog envelope bounded it (tests/runtime/test_failsafes.py flies it).
name: crowded-layout_147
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
  x_m: -0.143
  y_m: 0.195
  yaw_deg: 45.632
- name: box2
  size_m: [0.4, 0.4]
  x_m: -0.763
  y_m: 0.797
  yaw_deg: 29.744
- name: box3
  size_m: [0.4, 0.4]
  x_m: -0.744
  y_m: 0.169
  yaw_deg: 10.32
- name: box4
  size_m: [0.4, 0.4]
  x_m: 0.519
  y_m: 0.867
  yaw_deg: 28.156
- name: walker1
  size_m: [0.4, 0.4]
  path_m:
  - [-1.2, -0.432]
  - [1.2, -0.432]
  speed_mps: 0.231
sim:
  start: {x_m: 0.0, y_m: -1.6, z_m: 0.0, yaw_deg: 90.0}
