# The flight behind tests/data/replay_hover.mcap (see tests/data/README.md).
name: replay_hover
waypoints:
  - {x_m: 0.3, y_m: 0.0, z_m: 1.0, yaw_deg: 20, hold_s: 1.0}
on_finish: land
sim:
  occlusions: [{start_s: 4.0, duration_s: 0.5}]
