# Generalist, phase 2 of 2 (docs/generalisation.md): safety. From phase 1's final model
# (ppo_generalist_consistent_phase1.yml), overspeed terminates at a 1 % tolerance (half the evaluation's),
# overspeed weight 2 s per m/s, standard slide, the same tracks (mixed_open), starts and observation
# (braking_lookahead, throttle_lookahead, exact_braking_need), 2 M steps, checkpoints every 250 k.
# Selection (scripts/select_generalist.py --suites validation-v1,validation-open-v1, rule v2): over every
# checkpoint of every seed, the highest finish rate on the 12 FS validation tracks 100 000…100 011 and the
# 6 open validation tracks 100 000…100 005 together, then the lowest mean ratio to QSS (never the held-out
# suites). Same content as agents/ablations/ppo_generalist_v10_consistent.yml (the file the shipped runs
# were trained with). Reproduce one seed N:
#   fs-lap train --config agents/ppo_generalist_consistent_phase1.yml --seed N --run-dir runs/v10_consistent_sN_p1
#   fs-lap train --config agents/ppo_generalist_consistent.yml --seed N \
#       --init-model runs/v10_consistent_sN_p1/final_model.zip --run-dir runs/v10_consistent_sN
FSLap-v0:
  n_envs: 32
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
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
    overspeed: terminate
    overspeed_tolerance: 0.01
    overspeed_weight: 2.0
    stall_fraction: 0.3
    action_gain: 2.0
  eval_kwargs: {track_kind: mixed, overspeed_tolerance: 0.02, stall_fraction: 0.0, track_seeds: [100000, 100012]}
  seed: 0
  eval_freq: 100000
  checkpoint_freq: 250000
