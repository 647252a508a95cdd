# mocapnav default configuration. Every key is optional in a user config (--config FILE):
# give only what you change. Units are in the key names: _m metres, _s seconds, _mps m/s,
# _rad radians, _deg degrees, _hz hertz, _per_s 1/s. World frame: x forward, y left, z up.
# A test keeps this file identical to the built-in defaults.

drone:
  rigid_body: drone          # the drone's rigid-body name in the mocap stream
  hull_radius_m: 0.3         # used for collisions (simulator) and clearances

mocap:
  up_axis: y                 # Motive streams Y-up by default; z if its stream is set to Z-up
  natnet_multicast_group: null   # unicast (recommended); Motive's multicast: 239.255.42.99
  natnet_data_port: 1511     # the multicast data port
  # the rate the mocap streams at, Hz; 0: the rate a NatNet server declares (its answer to
  # "FrameRate"), else the rate measured on the ground. Frames arriving more than 1.6 times
  # as fast for a second are a mocap_conflict (forged frames mixed in)
  expected_rate_hz: 0.0

estimator:                   # the drone's state estimator (docs/architecture.md, "The core")
  kind: cv                   # cv: constant-velocity Kalman filter; ekf: attitude-driven EKF
  # White-acceleration process noise. The thesis used 0.2 m/s^2 and 0.1 rad/s^2; the AR.Drone
  # accelerates at up to 2 m/s^2, so the filter's velocity lags with those and the loop is
  # less damped. 1.0 keeps the velocity honest with mocap noise of 0.15 mm.
  accel_noise_xyz_mps2: [1.0, 1.0, 1.0]
  accel_noise_yaw_radps2: 0.5
  meas_sigma_xyz_m: [0.003, 0.003, 0.003]   # thesis: 0.01; a mocap is better (see docs/configuration.md)
  meas_sigma_yaw_rad: 0.01
  coast_period_s: 0.03       # publish a prediction every period while the body is lost
  fuse_vehicle_velocity: true      # while the pose is lost, fuse the vehicle's own velocity
  vehicle_velocity_sigma_mps: 0.05 # (AR.Drone optical flow, MAVLink local velocity)
  # the outlier gate: a pose is refused when its innovation is improbable (squared
  # Mahalanobis distance over x, y, z above gate_chi2) and large (> gate_min_m), or its yaw
  # jumps by more than flip_max_rad; after reset_after_rejections refusals in a row the filter
  # starts over at the new pose
  gate_chi2: 25.0
  gate_min_m: 0.2
  flip_max_rad: 0.8
  reset_after_rejections: 12
  ekf:                       # kind ekf only: its motion model and the vehicle's sensors
    drag_per_s: 0.58         # v' = R(yaw) g tan(tilt) - drag v (the AR.Drone's, identified)
    accel_psd_xy_m2ps3: 5.0  # what the model misses (wind, the tilt between samples)
    accel_psd_z_m2ps3: 1.0   # no climb model: constant climb rate
    yaw_accel_psd_rad2ps3: 0.25
    tilt_bias_sigma_mps2: 0.3            # the attitude's trim error, as an acceleration
    tilt_bias_walk_mps2_per_sqrt_s: 0.02
    flow_bias_sigma_mps: 0.05            # the optical flow's bias
    flow_bias_walk_mps_per_sqrt_s: 0.1   # learnt within ~1 s (the AR.Drone redraws it)
    altitude_sigma_m: 0.03   # ultrasound, fused while the pose is lost...
    altitude_gate_m: 0.15    # ...unless this far off the prediction (an obstacle below)
    attitude_timeout_s: 0.5  # an older attitude no longer drives the model
    max_step_s: 0.02         # the prediction's longest integration step

preflight:                   # checked before every take-off and in the air (docs/safety.md)
  enabled: true
  window_s: 1.0              # the drone tracked for this long before take-off...
  rate_min_hz: 20.0          # ...at least this often
  steady_m: 0.05             # and at rest: its pose within this
  floor_z_max_m: 0.3         # on the floor: |z| within this (a Y-up stream read as Z-up is not)
  battery_takeoff_pct: 30.0
  climb_check_m: 0.3         # take-off: after this much motion most of it must be +z
  heading_tolerance_rad: 0.5235987755982988   # first horizontal motion within 30 deg...
  heading_check_m: 0.3       # ...of the commanded direction, over this distance
  heading_min_mps: 0.2       # measured while at least this fast a demand holds

failsafe:                    # the failsafe ladder (docs/safety.md)
  coast_s: 0.5               # fly on the filter's prediction this long after the last pose...
  coast_measured_s: 0.5      # ...or this long while the vehicle's own velocity is fused into it
  coast_sigma_max_m: 0.15    # ...or until its position sigma passes this; then hover onboard
  lost_land_s: 3.0           # still no pose this long after the last one: land
  link_timeout_s: 1.0        # no navdata / heartbeat this long: the link is lost (hover asked)
  link_lost_end_s: 10.0      # lost this long: land (queued until the vehicle answers)
  land_retry_s: 20.0         # a land / emergency queued on a lost link: kept this long, then the flight ends unconfirmed
  battery_warn_pct: 20.0     # below: a warning
  battery_land_pct: 10.0     # below: land
  watchdog_envelope: true    # each command safe to be the vehicle's last (docs/safety.md)

plausibility:                # what the mocap and the vehicle may report (else dropped, counted)
  room_xy_m: 50.0            # |x|, |y| of a tracked pose, world frame
  room_z_min_m: -5.0
  room_z_max_m: 20.0
  speed_max_mps: 10.0        # a vehicle-reported speed above this is refused
  battery_min_pct: 0.0
  battery_max_pct: 100.0

link:                        # the link to the drone; the --link URL picks the protocol
  ardrone:
    command_rate_hz: 30.0      # AT REF/PCMD rate from the latest control output (SDK: ~30 Hz; see docs/lab.md)
    send_control_limits: true  # CONFIG control:* from velocity_loop at start-up, acknowledged
    no_navdata_warn_s: 2.0     # no navdata this long: say so (is the drone's Wi-Fi joined?)
    navdata: demo              # demo (15 Hz) or full (200 Hz: IMU, ultrasound, optical flow)
  mavlink:
    flavour: px4               # px4 (OFFBOARD) or ardupilot (GUIDED); ?flavour= in the URL wins
    position_message: vision_position_estimate   # or odometry, or att_pos_mocap (not fused)
    position_rate_hz: 30.0     # steady external-position rate (PX4 asks 30-50 Hz)
    serial_baud: 921600        # serial: links without a baud in the URL
    ekf_origin_lat_deg: 47.397742   # ArduPilot's EKF origin without GPS (any plausible point)
    ekf_origin_lon_deg: 8.545594
    ekf_origin_alt_m: 488.0         # above mean sea level

operator:                    # the pilot (docs/safety.md): joystick and dashboard keys
  joystick: null             # e.g. /dev/input/js0 (or --joystick); null: none
  joystick_mapping:          # Logitech Extreme 3D Pro; buttons as printed, axes as the kernel's
    manual_button: 1         # trigger: the pilot takes over
    autonomous_button: 3     # back to the mission, from where the drone is
    takeoff_combo: [6, 9]    # hold 6, press 9
    land_combo: [6, 12]      # hold 6, press 12
    emergency_button: 2      # thumb: motors off
    roll_axis: 0             # stick left/right -> body y
    pitch_axis: 1            # stick forward/back -> body x
    yaw_axis: 2              # twist -> yaw rate
    climb_axis: 3            # throttle -> climb rate
    climb_from_hat: false
    hat_climb_axis: 5
    dead_zone: 0.1
    expo: 0.3
    v_xy_max_mps: 0.5
    v_z_max_mps: 0.4
    yaw_rate_max_radps: 1.0
    invert_roll: false
    invert_pitch: false
    invert_yaw: false
    invert_climb: false
  keyboard:                  # in the dashboard: keys nudge a manual velocity that decays
    step: 0.25               # each key press: this fraction of the limit
    hold_s: 0.3              # an axis returns to zero this long after its last key
    v_xy_max_mps: 0.5
    v_z_max_mps: 0.4
    yaw_rate_max_radps: 1.0

controller:                  # four PIDs: error -> velocity demand (derivative on measurement)
  x: {kp_per_s: 1.5, ki_per_s2: 0.5, kd: 0.0, i_max_mps: 0.2, out_max_mps: 0.5}
  y: {kp_per_s: 1.5, ki_per_s2: 0.5, kd: 0.0, i_max_mps: 0.2, out_max_mps: 0.5}
  z: {kp_per_s: 1.0, ki_per_s2: 0.2, kd: 0.0, i_max_mps: 0.1, out_max_mps: 0.5}
  yaw: {kp_per_s: 1.5, ki_per_s2: 0.0, kd: 0.0, i_max_radps: 0.1, out_max_radps: 1.0}

velocity_loop:               # AR.Drone only: velocity demand -> tilt/climb/yaw fractions
  tilt_max_rad: 0.209        # the drone's control:euler_angle_max (12 deg indoors)
  vz_max_mps: 0.7            # control:control_vz_max
  yaw_rate_max_radps: 1.75   # control:control_yaw (100 deg/s)
  drag_per_s: 0.58           # identified linear drag (tum_ardrone)
  kv_per_s: 2.5              # velocity-error gain
  kvz: 0.5

latency:                     # AR.Drone: the controller acts on the state predicted to when the
  enabled: false             # drone obeys (core/latency.py; docs/architecture.md, "The core");
                             # configs/latency.yaml turns it on with the gains it allows
  command_delay_s: 0.1       # from `mocapnav log identify LOG` (the AR.Drone's ~100 ms)
  tau_tilt_s: 0.1            # first-order tilt response
  tau_vz_s: 0.71             # first-order climb-rate response
  max_step_s: 0.01           # the prediction's longest step

avoidance:                   # potential field; distances are hull-to-surface clearances
  hull_radius_m: 0.3
  slope_per_m: 10.0          # inverse-sigmoid slope (thesis example: 10)
  centre_m: 0.45             # clearance where the weight is 0.5
  influence_m: 0.9           # no repulsion beyond this clearance
  repulsion_max_mps: 0.8
  blend: 0.65                # thesis "pond"
  out_max_mps: 0.5
  stall_window_s: 1.0        # no progress for this long while repelled = a local minimum
  stall_progress_m: 0.05
  tangent_mps: 0.4           # sliding speed around an obstacle when escaping
  # moving obstacles (velocity from their tracks): repelled by their predicted closest approach
  moving_min_mps: 0.05       # slower than this an obstacle is still (0: any velocity moves)
  threat_horizon_s: 5.0      # a closest approach this far ahead starts to push aside...
  threat_full_s: 2.5         # ...fully this close ahead
  threat_horizon_m: 2.0      # or by the walker's distance to go: starts at this...
  threat_full_m: 1.0         # ...fully at this (a slow walker close by)
  # routes around the obstacle map (visibility graph), re-planned at a few Hz
  plan_routes: true          # false: the thesis field and its escape alone
  route_clearance_m: 0.25    # planned hull-to-surface clearance...
  route_clearance_min_m: 0.2 # ...or this through a gap, when that is 20 % shorter
  free_way_shift_m: 0.35     # on a way known to be free a still box pushes as if this much farther
  replan_period_s: 0.25
  route_predict_s: 3.0       # a walker is planned around as the box it sweeps in this time
  route_switch_m: 0.3        # a new route must be this much shorter to replace the current
  # walkers waited for along the way (core/yielding.py): routes go round the still boxes
  yield_walkers: true        # false: step round every walker (docs/campaigns.md compares)
  yield_clearance_m: 0.15    # a walker's lane: its box, the hull and this much each side
  yield_margin_s: 0.5        # the walker's walk in this time is added to its lane's length
  yield_lookahead_m: 3.0     # the path ahead looked at for crossings

geofence:                    # virtual walls: a box in the world frame (docs/configuration.md)
  enabled: true              # false: no soft walls, no cut, missions not checked against it
  x_min_m: -3.0
  x_max_m: 3.0
  y_min_m: -3.0
  y_max_m: 3.0
  z_min_m: 0.0               # the floor
  z_max_m: 2.5               # the ceiling
  margin_m: 0.3              # soft-wall band inside each wall: pushed inward, no outward motion
  breach_m: 0.1              # further than this past a wall is a breach
  repulsion_max_mps: 0.5     # the soft walls' push at the wall (0 at the band's inner edge)

navigator:
  position_tolerance_m: 0.2  # per axis (thesis 0.20 m); a mission may override
  yaw_tolerance_deg: 8.6     # thesis 0.15 rad
  nominal_speed_mps: 0.2     # default mission time limit: path / this + holds + margins
  timeout_margin_s: 30.0
  takeoff_timeout_s: 15.0
  landing_timeout_s: 15.0
  first_pose_timeout_s: 5.0  # refuse to take off if the drone is not seen by then

sim:                         # the built-in simulator (docs/simulator.md)
  seed: 0
  vehicle:
    tilt_max_rad: 0.209
    vz_max_mps: 0.7
    yaw_rate_max_radps: 1.75
    tau_tilt_s: 0.1
    tau_vz_s: 0.71
    tau_yaw_s: 0.1
    drag_per_s: 0.58
    command_delay_s: 0.1
    hover_brake_s: 0.5
    hover_bias_mps: 0.03
    hover_bias_period_s: 5.0
    hover_noise_mps: 0.05
    takeoff_altitude_m: 0.8
    land_speed_mps: 0.5
    altitude_max_m: 3.0
    link_timeout_s: 2.0
    battery_drain_pct_per_s: 0.083333
    substep_s: 0.01
  mocap:
    rate_hz: 120.0
    latency_s: 0.005
    latency_jitter_s: 0.001
    pos_noise_m: 0.00015
    pos_bias_sigma_m: 0.0001
    pos_bias_tau_s: 1.0
    yaw_noise_rad: 0.001
    burst_p_lose: 0.0        # random occlusion bursts (two-state chain), 0 = off
    burst_p_recover: 0.2
    outlier_p: 0.0           # rare position jumps, 0 = off
    outlier_m: 0.5
    stream_up_axis: null     # test faults: the simulated Motive's own up axis (null: as mocap.up_axis)
    body_yaw_offset_deg: 0.0 # the drone's rigid body x axis this far off its nose
  wind:                      # Ornstein-Uhlenbeck per horizontal axis
    sigma_mps: 0.1
    tau_s: 2.0
    mean_w_mps: [0.0, 0.0]
