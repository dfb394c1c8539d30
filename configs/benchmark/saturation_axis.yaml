# The reserve shield with per-axis saturation (shields/saturation.py) on the default benchmark's
# goal-seeking runs: what the option that wins the every-step random-command test of `kiwi stress`
# costs a planner and the shipped PPO policy (docs/reliability.md, "Speed"). Compare with
# `make bench` (the default, saturation along the line).
robots: [kiwi, kiwi_tall]
shields: [reserve]
agents:
  - goto
  - ppo:policies/kiwi_tall-reserve/model.zip
shield_params:
  reserve: {saturation: axis}
