# PPO through a shield on KiwiDrive-v0 (SB3's names; rl-zoo3 reads rl_zoo3/ppo.yml, generated from this file).
# Loaded strictly by agents.train.TrainConfig: unknown keys are refused.
n_timesteps: 300000       # [env steps]; --timesteps overrides
policy: MlpPolicy
n_envs: 8                 # DummyVecEnv (faster than SubprocVecEnv on 2 cores)
n_steps: 256              # per env: 2048 steps per update
batch_size: 256
n_epochs: 10
learning_rate: 3.0e-4
lr_schedule: linear
gamma: 0.99               # per 20 ms control step: a 2 s horizon
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
policy_kwargs:
  net_arch: [64, 64]
  activation_fn: tanh
  log_std_init: -0.5
  goal_features: true
reward: {}                # RewardWeights overrides for the training envs
env_options: {}           # other gym.make options, training envs only
shield_params: {}
eval_freq: 50000          # [env steps]
eval_episodes: 20
checkpoint_freq: 100000   # [env steps]
torch_threads: 1
