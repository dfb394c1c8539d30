# PPO through each shield over five seeds at the training default (configs/train/ppo.yaml:
# 300000 steps, 8 envs): 15 trials of a few minutes each on one core. kiwi sweep default.
# Loaded strictly by kiwi_tools.sweep.load_sweep: unknown keys are refused.
config: ppo
base:
  robot: kiwi_tall
grid:
  shield: [reserve, constant-safe, none]
  seed: [0, 1, 2, 3, 4]
