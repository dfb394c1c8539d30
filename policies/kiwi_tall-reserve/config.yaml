# Effective training config of this run; rerun with:
#   kiwi train --shield reserve --robot kiwi_tall --env KiwiDrive-v0 --seed 1 --timesteps 300000 --config policies/kiwi_tall-reserve/config.yaml
# (the `run` block is informational; kiwi train reads the rest.)
n_timesteps: 300000
policy: MlpPolicy
n_envs: 8
n_steps: 256
batch_size: 256
n_epochs: 10
learning_rate: 0.0003
lr_schedule: linear
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
target_kl: null
policy_kwargs:
  net_arch:
  - 64
  - 64
  activation_fn: tanh
  log_std_init: -0.5
  ortho_init: true
  goal_features: true
reward: {}
env_options: {}
shield_params: {}
eval_freq: 50000
eval_episodes: 20
checkpoint_freq: 100000
torch_threads: 1
run:
  shield: reserve
  robot: kiwi_tall
  env: KiwiDrive-v0
  seed: 1
  sb3_zip: model.zip
  weights: policy.safetensors
  weights_sha256: f97cf22ea8db12377d3a7a742d4abb77a5871bf35ad1ae00e8ede33960850c13
