# Thesis experiment 6a: a fixed 0.4 x 0.4 m box on the straight 3 m path; the drone goes around
# it, reaches y = 1.5 and returns.
name: obstacle_in_path
waypoints:
  - {x_m: 0.0, y_m: -1.5, z_m: 1.0, yaw_deg: 0, hold_s: 0.5}
  - {x_m: 0.0, y_m: 1.5, z_m: 1.0, hold_s: 0.5}
  - {x_m: 0.0, y_m: -1.5, z_m: 1.0, hold_s: 0.5}
on_finish: land
obstacles:
  - {name: box1, size_m: [0.4, 0.4], x_m: 0.0, y_m: 0.0}
sim:
  start: {x_m: 0.0, y_m: -1.5, z_m: 0.0, yaw_deg: 0}
