# Thesis experiment 6c: a box walking across the single-axis path while the drone flies it.
name: moving_obstacle
waypoints:
  - {x_m: 0.0, y_m: -1.5, z_m: 1.0, yaw_deg: 0, hold_s: 0.5}
  - {x_m: 0.0, y_m: 1.5, z_m: 1.0, hold_s: 0.5}
  - {x_m: 0.0, y_m: -1.5, z_m: 1.0, hold_s: 0.5}
on_finish: land
obstacles:
  - {name: walker, size_m: [0.4, 0.4], path_m: [[-2.0, 0.0], [2.0, 0.0]], speed_mps: 0.3}
sim:
  start: {x_m: 0.0, y_m: -1.5, z_m: 0.0, yaw_deg: 0}
