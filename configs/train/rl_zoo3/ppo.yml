# rl-zoo3's hyper-parameters for PPO, generated from configs/train/ppo.yaml by
# agents.train.config.rl_zoo3_yaml (do not edit: tests/agents/test_zoo.py fails when they differ).
# The loop settings (evaluation, checkpoints, threads) are flags. Train with:
#   python -m rl_zoo3.train --algo ppo --env KiwiDrive-v0 --gym-packages kiwi_env -conf configs/train/rl_zoo3/ppo.yml --eval-freq 50000 --eval-episodes 20 --save-freq 100000 --num-threads 1 --device cpu --seed 0
# The shield is the env's default (KiwiDrive-v0: reserve; KiwiDriveObstacles-v0: reserve+stop);
# another: --env-kwargs shield:"'constant-safe'"
KiwiDrive-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 8
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  learning_rate: lin_0.0003
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-0.5, ortho_init=True, features_extractor_class=__import__("agents.train").train.GoalFeatures)
  normalize: false
  monitor_kwargs: dict(info_keywords=("is_success",))
KiwiDriveObstacles-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 8
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  learning_rate: lin_0.0003
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-0.5, ortho_init=True, features_extractor_class=__import__("agents.train").train.GoalFeatures)
  normalize: false
  monitor_kwargs: dict(info_keywords=("is_success",))
