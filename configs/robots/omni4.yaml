# Four-omniwheel X drive: contact points at 45, 135, 225, 315 degrees,
# drive directions tangential (counter-clockwise). Over-actuated (n = 4).
mass: 16.0              # [kg]
yaw_inertia: 0.4        # [kg m^2]
cog: [0.0, 0.0]         # [m]
cog_height: 0.2         # [m]
gravity: 9.81           # [m/s^2]
wheel_radius: 0.05      # [m]
wheel_inertia: 4.0e-3   # [kg m^2]
wheels:
  - {position: [0.1767766952966369, 0.1767766952966369], drive_angle_deg: 135.0}
  - {position: [-0.1767766952966369, 0.1767766952966369], drive_angle_deg: 225.0}
  - {position: [-0.1767766952966369, -0.1767766952966369], drive_angle_deg: 315.0}
  - {position: [0.1767766952966369, -0.1767766952966369], drive_angle_deg: 45.0}
motor:
  max_speed: 30.0       # [rad/s]
  no_load_speed: 36.0   # [rad/s]
  stall_torque: 6.0     # [N m]
  peak_torque: 3.0      # [N m]
ground:
  mu_static: 0.7
  mu_kinetic: 0.55
