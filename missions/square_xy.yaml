# A 1.0 m square in the XY plane at 1 m height (thesis experiment 4, first part, is the
# 1.5 m square of missions/thesis/square_xy.yaml).
name: square_xy
waypoints:                      # visited in order; yaw optional (default: keep)
  - {x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 0, hold_s: 1.0}
  - {x_m: 1.0, y_m: 0.0, z_m: 1.0, hold_s: 1.0}
  - {x_m: 1.0, y_m: 1.0, z_m: 1.0, hold_s: 1.0}
  - {x_m: 0.0, y_m: 1.0, z_m: 1.0, hold_s: 1.0}
  - {x_m: 0.0, y_m: 0.0, z_m: 1.0, hold_s: 1.0}
tolerance: {position_m: 0.2, yaw_deg: 8.6}   # thesis: 0.20 m, 0.15 rad
on_finish: land
sim:
  start: {x_m: 0.0, y_m: 0.0, z_m: 0.0, yaw_deg: 0}
