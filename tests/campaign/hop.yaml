# The fault campaign tests' mission: up to 0.7 m, a 0.5 s hold, down (about 6 s of simulated
# flight, the take-off and the landing included).
name: hop
waypoints:
  - {x_m: 0.0, y_m: 0.0, z_m: 0.7, yaw_deg: 0, hold_s: 0.5}
on_finish: land
timeout_s: 15
