# Fine-tuning the generalist (agents/generalist_consistent, v10) on fb2020_endurance for 200 k steps, to
# compare with the specialist agents/fb2020_consistent (2 M steps from scratch). The specialist's own
# training settings (agents/ppo_fb2020_consistent.yml: random starts, penalised overspeed, stall rule,
# action gain 2), lr 3e-4; evaluation as the specialist's.
#   fs-lap train --config agents/ppo_generalist_consistent_finetune_fb2020.yml \
#       --init-model agents/generalist_consistent/model.zip --run-dir runs/finetune_consistent
FSLap-v0:
  n_envs: 32
  n_timesteps: !!float 2e5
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
    track: fb2020_endurance
    vehicle: ojaswat2020_consistent
    random_start: true
    overspeed: penalty
    overspeed_weight: 0.25
    stall_fraction: 0.3
    action_gain: 2.0
    braking_lookahead: true  # the generalist's observation (its policy takes it)
    throttle_lookahead: true
    exact_braking_need: true
    slide_loss: 0.0
  eval_kwargs: {overspeed: terminate, stall_fraction: 0.0, slide_loss: 2.0}
  seed: 0
  eval_freq: 16384
  checkpoint_freq: 50000
