# Thesis experiment 5: the pose stream cut for 2 s during the single-axis move (from 7 s after
# the simulator starts, while the drone flies toward y = 1.5).
name: occlusion_2s
waypoints:
  - {x_m: 0.0, y_m: -1.5, z_m: 1.0, yaw_deg: 0, hold_s: 1.0}
  - {x_m: 0.0, y_m: 1.5, z_m: 1.0, hold_s: 1.0}
  - {x_m: 0.0, y_m: -1.5, z_m: 1.0, hold_s: 1.0}
on_finish: land
sim:
  start: {x_m: 0.0, y_m: -1.5, z_m: 0.0, yaw_deg: 0}
  occlusions: [{start_s: 7.0, duration_s: 2.0, mode: absent}]
