# Thesis experiment 1: hover at (0, 0, 1) m, yaw 0, for 60 s.
name: hover_60s
waypoints:
  - {x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 0, hold_s: 60.0}
on_finish: land
