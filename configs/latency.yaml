# The AR.Drone with latency compensation (docs/architecture.md, "The core"; measured in
# docs/experiments.md, "Latency compensation"): the controller acts on the state predicted to
# when the drone obeys its command, which lets the x/y loops be twice as stiff. Use with
# --config configs/latency.yaml; replace the latency block with what `mocapnav log identify
# LOG` prints for your drone. Without the prediction these gains limit-cycle.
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
