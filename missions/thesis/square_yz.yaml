# Thesis experiment 4b: a 1 m square in the YZ plane (x = 0), between 0.75 m and 1.75 m high.
name: square_yz
waypoints:
  - {x_m: 0.0, y_m: -0.5, z_m: 0.75, yaw_deg: 0, hold_s: 1.0}
  - {x_m: 0.0, y_m: 0.5, z_m: 0.75, hold_s: 1.0}
  - {x_m: 0.0, y_m: 0.5, z_m: 1.75, hold_s: 1.0}
  - {x_m: 0.0, y_m: -0.5, z_m: 1.75, hold_s: 1.0}
  - {x_m: 0.0, y_m: -0.5, z_m: 0.75, hold_s: 1.0}
on_finish: land
sim:
  start: {x_m: 0.0, y_m: -0.5, z_m: 0.0, yaw_deg: 0}
