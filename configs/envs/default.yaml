# KiwiDrive-v0 / KiwiDriveObstacles-v0 options, all at their defaults (SI units).
# Use: gym.make("KiwiDrive-v0", config="default") or config="path/to/yours.yaml";
# keyword arguments to gym.make override single fields.
control_dt: 0.02          # [s] control period, 50 Hz like cmd_vel
sim_dt: 0.002             # [s] physics substep; must divide control_dt
arena_size: [6.0, 6.0]    # [m] walled arena centred on the origin
goal_distance: [0.5, 4.0] # [m] start-to-goal distance drawn each episode
goal_tolerance: 0.05      # [m] success radius
stop_speed: 0.1           # [m/s] success also needs the speed below this
time_limit: 20.0          # [s] truncation
observe_reserves: false   # append the shield's lambda and sigma to the observation
model_matching: false     # simulator validation mode: mu_k = mu_s, no roller drag
roller_damping: 0.5       # [N s/m] viscous resistance across the rollers
obstacles: [4, 8]         # obstacle count range (obstacles variant)
n_rays: 24                # range readings (obstacles variant)
ray_range: 3.0            # [m]
reward:
  progress: 1.0           # per metre of progress toward the goal
  time: -0.01             # per step
  success: 10.0
  slip: -0.05             # per sliding wheel per step
  tipover: -10.0
  collision: -10.0
faults:                   # all off; see FaultConfig and configs/benchmark/faults.yaml
  grip_patches: []
  payload_time: -1.0
  weak_wheel: -1
  encoder_noise: 0.0
  command_delay: 0
