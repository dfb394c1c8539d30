# A CI-sized sweep (kiwi sweep smoke): 2 shields x 2 seeds, a few hundred steps each, one env.
# Loaded strictly by kiwi_tools.sweep.load_sweep: unknown keys are refused.
config: ppo               # the training config every trial starts from (configs/train/ppo.yaml)
base:                     # shared by every trial: kiwi train's settings or training-config fields
  robot: kiwi_tall
  n_envs: 1
  n_steps: 128
  batch_size: 64
  n_epochs: 1
  eval_freq: 0            # one evaluation, at the end (an untrained policy runs each to the 20 s limit)
  eval_episodes: 1
  checkpoint_freq: 0
grid:                     # one trial per combination, the last key varying fastest
  shield: [reserve, none]
  seed: [0, 1]
  timesteps: [256]        # [env steps]
