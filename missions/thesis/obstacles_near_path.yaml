# Thesis experiment 6b: two fixed boxes just outside a 2 m square path; the path bends locally.
# Each box face is 0.35 m from its side of the square: on the straight line the hull (radius
# 0.3 m) would pass 0.05 m from it, so the field must bend the path inward.
name: obstacles_near_path
waypoints:
  - {x_m: -1.0, y_m: -1.0, z_m: 1.0, yaw_deg: 0, hold_s: 0.5}
  - {x_m: 1.0, y_m: -1.0, z_m: 1.0, hold_s: 0.5}
  - {x_m: 1.0, y_m: 1.0, z_m: 1.0, hold_s: 0.5}
  - {x_m: -1.0, y_m: 1.0, z_m: 1.0, hold_s: 0.5}
  - {x_m: -1.0, y_m: -1.0, z_m: 1.0, hold_s: 0.5}
on_finish: land
obstacles:
  - {name: box1, size_m: [0.4, 0.4], x_m: 0.0, y_m: -1.55}
  - {name: box2, size_m: [0.4, 0.4], x_m: 1.55, y_m: 0.0}
sim:
  start: {x_m: -1.0, y_m: -1.0, z_m: 0.0, yaw_deg: 0}
