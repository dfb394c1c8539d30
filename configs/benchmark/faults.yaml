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
  noise_only:                    # the two halves of `sensing`, to tell which one hurts
    encoder_noise: 0.3
  delay_only:
    command_delay: 1
# Reserve-shield margins (k_mu, k_n, k_tau; 1 = the model's exact boundary; roller_damping
# [N s/m], the shield's default 0.5 unless given, 0 = MODEL.md's free rollers), each a run of
# the `reserve` shield under every fault. Chosen from a sweep (docs/reliability.md, "Faults"):
margins:
  exact: {k_mu: 1.0, k_n: 1.0, k_tau: 1.0, roller_damping: 0.0}  # the model boundary: slips even with no fault
  default: {}                                  # the shield's defaults (shields.shield_margins of the spec)
  tip75: {k_mu: 0.9, k_n: 0.75, k_tau: 1.0}   # payload: CoG height x1.3 cuts the tipover limit to 1/1.3 = 0.77
  mu80: {k_mu: 0.8, k_n: 1.0, k_tau: 1.0}     # grip margin only: slip binds before tipover on kiwi_tall
  grip54: {k_mu: 0.54, k_n: 1.0, k_tau: 1.0}  # a 60 % grip patch: 0.9 x 0.6
  strong: {k_mu: 0.5, k_n: 0.6, k_tau: 0.6}   # everything at once
