# Thesis experiment 4a: a 1.5 m square in the XY plane at 1 m.
name: square_xy
waypoints:
  - {x_m: -0.75, y_m: -0.75, z_m: 1.0, yaw_deg: 0, hold_s: 1.0}
  - {x_m: 0.75, y_m: -0.75, z_m: 1.0, hold_s: 1.0}
  - {x_m: 0.75, y_m: 0.75, z_m: 1.0, hold_s: 1.0}
  - {x_m: -0.75, y_m: 0.75, z_m: 1.0, hold_s: 1.0}
  - {x_m: -0.75, y_m: -0.75, z_m: 1.0, hold_s: 1.0}
on_finish: land
sim:
  start: {x_m: -0.75, y_m: -0.75, z_m: 0.0, yaw_deg: 0}
