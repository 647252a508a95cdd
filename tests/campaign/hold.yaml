# The fault tests' mission: a short leg, then a 6 s hold, so that a fault at 6 s of simulated
# time comes in the mission phase (about 4 s to 12 s), whatever the speed of the leg.
name: hold
waypoints:
  - {x_m: 0.5, y_m: 0.0, z_m: 0.8, yaw_deg: 0, hold_s: 6.0}
on_finish: land
timeout_s: 30
