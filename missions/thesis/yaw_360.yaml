# Thesis experiment 3: a full 360 deg turn about z in place, in 90 deg steps (counter-clockwise:
# the wrapped error always takes the short way), passing through +-180 deg.
name: yaw_360
waypoints:
  - {x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 0, hold_s: 1.0}
  - {x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 90, hold_s: 1.0}
  - {x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 180, hold_s: 1.0}
  - {x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: -90, hold_s: 1.0}
  - {x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 0, hold_s: 1.0}
on_finish: land
