# Generalist, phase 1 of 2 (docs/generalisation.md): pace. PPO for ojaswat2020_consistent on generated
# tracks only: a new seeded track at every reset from training seeds 0…99 999 (track_kind mixed_open:
# seed % 3 = 0 autocross, 1 endurance, 2 open, the fast non-FS kind), random start positions and speeds
# from rest to the QSS speed, the braking need one step ahead and after a full-throttle step observed
# (braking_lookahead, throttle_lookahead), every braking need by the full-braking distance of a straight
# (exact_braking_need), overspeed penalised (not terminated), stall rule, action gain 2, lenient slide
# (slide_loss 0) as its specialist. Phase 2 (ppo_generalist_consistent.yml) starts from this run's final
# model. Same content as agents/ablations/ppo_generalist_v10_consistent_phase1.yml (the file the shipped
# runs were trained with).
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
