# PPO for the physically consistent car (ojaswat2020_consistent) on fb2020_endurance.
# Training env: random start positions/speeds (a curriculum over the whole lap), overspeed
# penalised and scrubbed rather than terminated, stalling (< 0.3 × QSS speed) ends the episode,
# action gain 2 (full throttle/brake at |action| ≥ 0.5), and a lenient slide (speed scrubbed
# back to the cap; with the default 2 × loss, a late brake into a slide often ends in a stall,
# and PPO learned to stay slow: 1.17 × QSS after 2 M steps). Evaluation: the standard flying lap
# from the start line, default slide, overspeed termination (2 % tolerance), no stall rule.
# RL Zoo hyperparameter format: the top-level key is the env id; `fs_lap_env` holds our own
# settings (RL Zoo reads only the env-id section).
FSLap-v0:
  n_envs: 32
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 6e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
fs_lap_env:
  env_kwargs:
    track: fb2020_endurance
    vehicle: ojaswat2020_consistent
    random_start: true
    overspeed: penalty
    overspeed_weight: 0.25
    stall_fraction: 0.3
    action_gain: 2.0
    slide_loss: 0.0
  eval_kwargs: {overspeed: terminate, stall_fraction: 0.0, slide_loss: 2.0}
  seed: 0
  eval_freq: 50000
  checkpoint_freq: 250000
