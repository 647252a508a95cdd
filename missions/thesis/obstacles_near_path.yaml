# Thesis experiment 6b: two fixed boxes near a 2 m square path; the path bends locally.
name: obstacles_near_path
waypoints:
  - {x_m: -1.0, y_m: -1.0, z_m: 1.0, yaw_deg: 0, hold_s: 0.5}
  - {x_m: 1.0, y_m: -1.0, z_m: 1.0, hold_s: 0.5}
  - {x_m: 1.0, y_m: 1.0, z_m: 1.0, hold_s: 0.5}
  - {x_m: -1.0, y_m: 1.0, z_m: 1.0, hold_s: 0.5}
  - {x_m: -1.0, y_m: -1.0, z_m: 1.0, hold_s: 0.5}
on_finish: land
obstacles:
  - {name: box1, size_m: [0.4, 0.4], x_m: 0.0, y_m: -0.55}
  - {name: box2, size_m: [0.4, 0.4], x_m: 1.5, y_m: 0.0}
sim:
  start: {x_m: -1.0, y_m: -1.0, z_m: 0.0, yaw_deg: 0}
