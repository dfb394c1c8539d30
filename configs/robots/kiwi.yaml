# Lab base: a small three-omniwheel (kiwi) robot. SI units throughout.
mass: 12.0              # [kg]
yaw_inertia: 0.25       # [kg m^2] about the CoG
cog: [0.0, 0.0]         # [m] in the body frame
cog_height: 0.10        # [m]
gravity: 9.81           # [m/s^2]
wheel_radius: 0.05      # [m]
wheel_inertia: 4.0e-3   # [kg m^2] wheel plus reflected rotor
wheels:
  layout: kiwi
  distance: 0.20        # [m] centre to contact point
  first_angle_deg: 0.0  # wheel 0 at the front
motor:
  max_speed: 30.0       # [rad/s] highest wheel-speed setpoint
  no_load_speed: 36.0   # [rad/s]
  stall_torque: 6.0     # [N m] at the wheel shaft
  peak_torque: 3.0      # [N m] current limit at the wheel shaft
ground:
  mu_static: 0.7
  mu_kinetic: 0.55
