# Thesis experiment 4c: a double square in XY, the first at 1 m, the second at 1.5 m.
name: double_square
waypoints:
  - {x_m: -0.75, y_m: -0.75, z_m: 1.0, yaw_deg: 0, hold_s: 1.0}
  - {x_m: 0.75, y_m: -0.75, z_m: 1.0, hold_s: 1.0}
  - {x_m: 0.75, y_m: 0.75, z_m: 1.0, hold_s: 1.0}
  - {x_m: -0.75, y_m: 0.75, z_m: 1.0, hold_s: 1.0}
  - {x_m: -0.75, y_m: -0.75, z_m: 1.0, hold_s: 1.0}
  - {x_m: -0.75, y_m: -0.75, z_m: 1.5, hold_s: 1.0}
  - {x_m: 0.75, y_m: -0.75, z_m: 1.5, hold_s: 1.0}
  - {x_m: 0.75, y_m: 0.75, z_m: 1.5, hold_s: 1.0}
  - {x_m: -0.75, y_m: 0.75, z_m: 1.5, hold_s: 1.0}
  - {x_m: -0.75, y_m: -0.75, z_m: 1.5, hold_s: 1.0}
on_finish: land
sim:
  start: {x_m: -0.75, y_m: -0.75, z_m: 0.0, yaw_deg: 0}
