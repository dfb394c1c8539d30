# A small sweep for timing the backends (benchmarks/scale.py) and a first look at the figure:
# 2 shields x 2 seeds, 4096 steps each on 2 envs, evaluated twice. kiwi sweep small.
# Loaded strictly by kiwi_tools.sweep.load_sweep: unknown keys are refused.
config: ppo
base:
  robot: kiwi_tall
  timesteps: 4096         # [env steps]
  n_envs: 2
  n_steps: 256
  batch_size: 128
  n_epochs: 4
  eval_freq: 2048         # [env steps]
  eval_episodes: 2
  checkpoint_freq: 0
grid:
  shield: [reserve, none]
  seed: [0, 1]
