# Team Ojaswat 2020 Formula Student car, exactly as the paper's MATLAB models it
# (the paper docs/model.md §2 cites). A reproduction, not a physically consistent car:
# gearbox ratios without the primary/final reduction, no grip cap on traction,
# constant 2.5 g braking that ignores grip and drag.
name: ojaswat2020
description: "Paper model (Team Ojaswat 2020), radius term with m = 320 kg as in its table"
mass_kg: 320.0
gravity_m_s2: 9.81
mu: 1.0
cl_a_m2: 1.2
cd_a_m2: 0.8926
air_density_kg_m3: 1.2
rolling_coeff: 0.02
wheel_radius_m: 0.2286
engine_torque_nm: 54.9
gear_ratios: [2.78, 2.05, 1.68, 1.45, 1.30, 1.18]
final_drive_ratio: 1.0
gear_speed_limits_m_s: [23.89, 32.5, 39.722, 46.11, 51.388]
brake_decel_m_s2: 24.52
traction_grip_limited: false
friction_ellipse: false
accel_floor_zero: true
rev_limited: false
min_turn_radius_m: 2.5
sources:
  mass_kg: "paper text: m = 320 kg"
  mu: "paper code: μ = 1"
  cl_a_m2: "paper code: Cl = 1.2, A = 1 m² (Froll uses 1.2*1.2*v²/2 with ρ = 1.2)"
  cd_a_m2: "paper code Fdrag: Cd = 0.8926, Af = 1"
  rolling_coeff: "paper code Froll: 0.02"
  engine_torque_nm: "paper code Ftrac: 54.9 N·m (text derives 59.4 from 69 kW at 12 000 rpm)"
  gear_ratios: "paper gearsel(): gearbox ratios only"
  gear_speed_limits_m_s: "paper gearsel() thresholds; 6th gear above 51.388 m/s"
  brake_decel_m_s2: "paper code: 24.52 m/s² (2.5 g)"
  accel_floor_zero: "paper anew(): an = max(0, acalc)"
  min_turn_radius_m: "assumption: steering-lock limit of an FS car (the paper's tightest corner, C13, is 3.03 m)"
