# A short hop beside a box: the campaign tests' mission (about 9 s of simulated flight).
name: short
waypoints:
  - {x_m: 1.0, y_m: 0.0, z_m: 0.8, yaw_deg: 0}
on_finish: land
timeout_s: 15     # bounds a run stuck behind a walker in a generated layout
obstacles:
  - {name: box1, size_m: [0.3, 0.3], x_m: 0.5, y_m: 0.7}
