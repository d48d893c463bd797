# The PPO strategy agent at the points-optimal budget: 95.0 % of the flat-out energy, the budget on
# the run's time–energy front that maximises FSAE endurance + efficiency points (`fs-lap endurance`:
# 10852 kJ of 11421 kJ). Reward: time with the hard energy limit, the pace shaping at twice the
# optimum's λ there (0.0029 s/kJ; potential-based: it changes no run's return), the learning rate
# falling linearly to 0 (RL Zoo's lin_), the policy's initial noise σ = e^−1.5 = 0.22 (at −1 the
# noise's clipping at "no lift" made the stochastic policy lift more than its mean, and the
# deterministic policy ran dry); the points are measured at the end (docs/strategy.md §6).
FSEndurance-v0:
  n_envs: 8
  n_timesteps: !!float 6e5
  policy: MlpPolicy
  n_steps: 288
  batch_size: 576
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
fs_lap_env:
  env_kwargs:
    track: fb2020_endurance
    vehicle: ojaswat2020
    control: strategy
    reward: time
    energy_fraction: 0.95
    energy_price_s_per_kj: 0.006  # pace shaping (sums to 0 per run): 2 × the optimum's λ at 95 %
  seed: 0
  eval_freq: 23040
  checkpoint_freq: 46080
