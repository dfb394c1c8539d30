# The fault suite (kiwi benchmark --faults): faults the simulator injects while the
# shield keeps its nominal spec, x reserve-shield margins. Open-arena moves through
# the arena centre (start and goal symmetric about it), kiwi_tall, goto planner.
robots: [kiwi_tall]
shields: [reserve, constant-safe]
agents: [goto]
directions: 12
distances: [3.0]
obstacle_layouts: 0
reference: false
trace_scenario: [180.0, 3.0]
trace_robot: kiwi_tall
faults:
  none: {}
  low_grip:                      # a floor patch at the centre where mu drops to 60 %
    grip_patches: [[0.0, 0.0, 1.0, 0.6]]
  payload:                       # +40 % mass, +30 % CoG height, 0.8 s into the move
    payload_time: 0.8
    payload_mass_scale: 1.4
    payload_cog_height_scale: 1.3
  weak_motor:                    # wheel 1 at 60 % of its peak torque
    weak_wheel: 1
    weak_torque_scale: 0.6
  sensing:                       # encoder noise and a one-step command delay
    encoder_noise: 0.3
    command_delay: 1
margins:                         # {} = the shield's default (k_mu 0.9)
  exact: {k_mu: 1.0, k_n: 1.0, k_tau: 1.0}
  default: {}
  mild: {k_mu: 0.85, k_n: 0.8, k_tau: 0.9}
  grip60: {k_mu: 0.55, k_n: 0.8, k_tau: 0.9}
  strong: {k_mu: 0.5, k_n: 0.6, k_tau: 0.6}
