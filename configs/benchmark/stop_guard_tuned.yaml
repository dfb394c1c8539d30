# The stop guard against Nav2's constant-deceleration guard tuned to the same zero-collision result
# (kiwi benchmark --config configs/benchmark/stop_guard_tuned.yaml). The deceleration 0.35 m/s² is
# the largest of 2.14 (the default: the weakest braking direction at rest), 1.5, 1.0, 0.7, 0.5, 0.35
# with which `kiwi stress --env KiwiDriveObstacles-v0 --generated 0 --shields reserve+stop-const
# --shield-param reserve+stop-const.stop_decel=D --steps 20000` crashed no robot (docs/reliability.md).
robots: [kiwi, kiwi_tall]
shields: [reserve+stop, reserve+stop-const]
agents: [goto]
shield_params:
  reserve+stop-const: {stop_decel: 0.35}
