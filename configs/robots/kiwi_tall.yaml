# Tall service robot on a kiwi drive: high CoG, so load transfer matters.
# The slip limit at rest toward wheel 0 is about twice that away from it.
mass: 20.0              # [kg]
yaw_inertia: 0.6        # [kg m^2] about the CoG
cog: [0.0, 0.0]         # [m]
cog_height: 0.24        # [m]
gravity: 9.81           # [m/s^2]
wheel_radius: 0.05      # [m]
wheel_inertia: 4.0e-3   # [kg m^2]
wheels:
  layout: kiwi
  distance: 0.25        # [m]
  first_angle_deg: 0.0
motor:
  max_speed: 30.0       # [rad/s]
  no_load_speed: 36.0   # [rad/s]
  stall_torque: 6.0     # [N m]
  peak_torque: 4.0      # [N m]
ground:
  mu_static: 0.6
  mu_kinetic: 0.5
