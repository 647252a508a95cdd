# The AR.Drone with latency compensation (docs/architecture.md, "The core"; measured in
# docs/experiments.md, "Latency compensation" and "The occlusion"): the controller acts on the
# state predicted to when the drone obeys its command, which lets the x/y loops be twice as
# stiff. Use with --config configs/latency.yaml; replace the latency block with what
# `mocapnav log identify LOG` prints for your drone. Without the prediction these gains
# limit-cycle.
latency:
  enabled: true
  command_delay_s: 0.1
  tau_tilt_s: 0.1
  tau_vz_s: 0.71
controller:
  x: {kp_per_s: 3.0, ki_per_s2: 1.0, kd: 0.3}
  y: {kp_per_s: 3.0, ki_per_s2: 1.0, kd: 0.3}
velocity_loop:
  kv_per_s: 4.0
# full navdata (200 Hz optical flow): across an occlusion the estimate dead-reckons on the
# flow, and at demo navdata's 15 Hz its noise alone is about 1 cm over a 2 s gap
link:
  ardrone:
    navdata: full
# fly a gap on the estimate while the flow is fused into it (then the onboard hover)
failsafe:
  coast_measured_s: 2.5
