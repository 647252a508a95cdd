# Thesis experiment 2: single-axis move from (0, -1.5) to (0, 1.5, 1) and back.
name: single_axis
waypoints:
  - {x_m: 0.0, y_m: -1.5, z_m: 1.0, yaw_deg: 0, hold_s: 1.0}
  - {x_m: 0.0, y_m: 1.5, z_m: 1.0, hold_s: 1.0}
  - {x_m: 0.0, y_m: -1.5, z_m: 1.0, hold_s: 1.0}
on_finish: land
sim:
  start: {x_m: 0.0, y_m: -1.5, z_m: 0.0, yaw_deg: 0}
