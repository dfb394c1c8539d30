# KiwiDrive-v0 / KiwiDriveObstacles-v0 options (SI units). Use:
#   gym.make("KiwiDrive-v0", config="default") or config="path/to/yours.yaml";
# keyword arguments to gym.make override single options.
#
# This preset sets nothing: the defaults are defined once, in the dataclasses
# (kiwi_env.env_config.EnvConfig, RewardWeights, FaultConfig, and
# kiwi_env.sim_types.SimConfig for the simulator's settings). A file of your
# own sets only what it changes, with these names (unknown keys are refused):
#
#   control_dt        [s] control period
#   sim_dt            [s] physics substep; must divide control_dt
#   arena_size        [m] [width, height] of the walled arena centred on the origin
#   chassis_radius    [m] collision circle; 0 derives it from the wheel positions
#   roller_damping    [N s/m] viscous resistance across the rollers
#   model_matching    simulator validation mode: mu_k = mu_s, no roller drag
#   speed_kp          [N m s/rad] wheel speed controller, proportional gain
#   speed_ki          [N m/rad] wheel speed controller, integral gain
#   wall_friction     Coulomb friction of the bumper on walls and obstacles
#   bumper_stop       a chassis contact cuts the drives until the next reset
#   goal_distance     [m] [min, max] start-to-goal distance drawn each episode
#   goal_tolerance    [m] success radius
#   stop_speed        [m/s] success also needs the speed below this
#   time_limit        [s] truncation
#   observe_reserves  append the shield's lambda and sigma to the observation
#   observe_wheels    the encoder wheel speeds in the observation (false: the same size on any robot)
#   obstacles         [min, max] obstacle count (obstacles variant)
#   n_rays            range readings (obstacles variant)
#   ray_range         [m] range sensor reach
#   reward:           progress, time, success, slip, tipover, collision
#   faults:           grip_patches, payload_time, payload_mass_scale,
#                     payload_cog_height_scale, weak_wheel, weak_torque_scale,
#                     encoder_noise, command_delay (see configs/benchmark/faults.yaml)
#
# For example:
#   control_dt: 0.05
#   speed_kp: 120.0
#   reward:
#     slip: -0.1
