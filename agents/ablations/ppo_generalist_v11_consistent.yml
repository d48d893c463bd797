# Ablation v11 (consistent car): v10's phase 2 run for 2 M more steps, from each seed's v10 final model
# (4 M safety steps in all); nothing else changed. Reproduce one seed N:
#   fs-lap train --config agents/ablations/ppo_generalist_v11_consistent.yml --seed N \
#       --init-model runs/v10_consistent_sN/final_model.zip --run-dir runs/v11_consistent_sN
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
