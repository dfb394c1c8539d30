# The default time-to-goal suite (kiwi benchmark). SI units; angles in degrees.
robots: [kiwi, kiwi_tall]
shields: [reserve, reserve+stop, reserve+stop-const, constant-safe, constant-datasheet, none]
agents:                   # goto: the scripted planner; ppo:PATH runs with the robot/shield it was trained with
  - goto
  - ppo:policies/kiwi_tall-reserve/model.zip
  - ppo:policies/kiwi_tall-constant-safe/model.zip
  - ppo:policies/kiwi_tall-none/model.zip
directions: 24            # open arena: goals every 15 degrees from the body's +x (wheel 0)
distances: [1.0, 3.0]     # [m]
heading_deg: 0.0          # start heading; start and goal symmetric about the arena centre
obstacle_layouts: 10      # KiwiDriveObstacles-v0 seeds obstacle_seed .. obstacle_seed + 9
obstacle_seed: 1000
reference: true           # time-optimal reference (committed cache; new times in the user cache)
reference_method: collocation
time_limit: 20.0          # [s]
trace_scenario: [180.0, 3.0]   # direction [deg], distance [m] whose paths and lambda/sigma are plotted
trace_robot: kiwi_tall
