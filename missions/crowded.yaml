# A crowded room: a 3.2 m there-and-back path, a half turn to face home on the way back, three
# boxes of 0.4 m near the path and a walker crossing it at 0.3 m/s. Its path is the base of the
# crowded layout family: 'mocapnav campaign missions/crowded.yaml --layouts 200 --out
# runs/crowded' replaces these obstacles by 2-5 boxes of 0.4 m near the path and, in 60 % of
# the layouts, a walker crossing it at 0.2-0.4 m/s (docs/campaigns.md); '--family two_walkers',
# 'stopping_walker' or 'narrow_gap' draws the harder families around the same path.
name: crowded
waypoints:
  - {x_m: 0.0, y_m: -1.6, z_m: 1.0, yaw_deg: 90, hold_s: 0.5}
  - {x_m: 0.0, y_m: 1.6, z_m: 1.0, hold_s: 0.5}
  - {x_m: 0.0, y_m: 1.6, z_m: 1.0, yaw_deg: -90, hold_s: 0.5}
  - {x_m: 0.0, y_m: -1.6, z_m: 1.0, hold_s: 0.5}
tolerance: {position_m: 0.2, yaw_deg: 8.6}
on_finish: land
timeout_s: 120                  # the boxes make the path longer than the default allows
obstacles:
  - {name: box1, size_m: [0.4, 0.4], x_m: 0.55, y_m: -0.5, yaw_deg: 20}
  - {name: box2, size_m: [0.4, 0.4], x_m: -0.6, y_m: 0.2}
  - {name: box3, size_m: [0.4, 0.4], x_m: 0.5, y_m: 0.8, yaw_deg: 45}
  - {name: walker1, size_m: [0.4, 0.4], path_m: [[-1.2, 0.0], [1.2, 0.0]], speed_mps: 0.3}
sim:
  start: {x_m: 0.0, y_m: -1.6, z_m: 0.0, yaw_deg: 90}
