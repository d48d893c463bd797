# Ablation v10, phase 1 (consistent car): v9's phase 1 on track_kind mixed_open (a third open tracks); v9:
# v4's phase 1 with exact_braking_need (every braking need by the
# full-braking distance of a straight, a⁻ rising with downforce: 1 is the braking envelope). The test of
# the diagnosis in docs/generalisation.md: the default need reads 0.77 on fb2020 where the car must
# already brake fully, and the generalists brake from a need of about 1, too late at 40+ m/s.
FSLap-v0:
  n_envs: 32
  n_timesteps: !!float 1e6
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
    track: generated
    track_seeds: [0, 100000]
    track_kind: mixed_open
    vehicle: ojaswat2020_consistent
    random_start: true
    random_start_speed: [0.0, 1.0]
    braking_lookahead: true
    throttle_lookahead: true
    exact_braking_need: true
    overspeed: penalty
    overspeed_weight: 0.25
    stall_fraction: 0.3
    action_gain: 2.0
    slide_loss: 0.0
  eval_kwargs: {track_kind: mixed, overspeed: terminate, stall_fraction: 0.0, slide_loss: 2.0, track_seeds: [100000, 100012]}
  seed: 0
  eval_freq: 250000
  checkpoint_freq: 500000
