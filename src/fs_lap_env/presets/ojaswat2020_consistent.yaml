# The Ojaswat 2020 car made physically consistent (docs/model.md §3): overall drive ratio,
# power cap, traction and braking capped by tyre grip, aero drag during braking,
# and a friction ellipse so corner exit is grip-limited.
name: ojaswat2020_consistent
description: "Physically consistent Ojaswat 2020: overall ratios, grip-capped traction/braking, friction ellipse"
mass_kg: 320.0
gravity_m_s2: 9.81
mu: 1.0
cl_a_m2: 1.2
cd_a_m2: 0.8926
air_density_kg_m3: 1.2
rolling_coeff: 0.02
wheel_radius_m: 0.2286
engine_torque_nm: 54.9
power_cap_w: 69000.0
drivetrain_efficiency: 1.0
gear_ratios: [2.78, 2.05, 1.68, 1.45, 1.30, 1.18]
final_drive_ratio: 4.30
redline_rpm: 12000.0
brake_decel_m_s2: null
traction_grip_limited: true
friction_ellipse: true
accel_floor_zero: false
rev_limited: true
min_turn_radius_m: 2.5
sources:
  mass_kg: "paper text: m = 320 kg"
  mu: "paper: μ = 1 (one tyre friction for traction, braking and cornering)"
  cl_a_m2: "paper: Cl·A = 1.2 m²"
  cd_a_m2: "paper: Cd·A = 0.8926 m²"
  rolling_coeff: "paper: 0.02"
  engine_torque_nm: "paper code: 54.9 N·m, flat up to the redline"
  power_cap_w: "paper text: 69 kW at 12 000 rpm (54.9 N·m × 12 000 rpm = 69.0 kW, so the cap meets the torque at the redline)"
  drivetrain_efficiency: "not given by the paper; 1.0 keeps its figures comparable (set ~0.9 for a chain drive)"
  gear_ratios: "paper gearsel(): gearbox ratios"
  final_drive_ratio: "inferred: 12 000 rpm at the top of each of the paper's speed bands with a 0.2286 m wheel gives overall ≈ 4.30 × the gearbox ratio for every gear (docs/model.md §3)"
  redline_rpm: "paper text: max engine speed 12 000 rpm"
  brake_decel_m_s2: "null: braking is μ N (incl. downforce) plus drag and rolling"
  friction_ellipse: "lateral use reduces the longitudinal grip: sqrt((μN)² − F_lat²); the corner cap is the speed the car can hold"
  rev_limited: "no drive above 12 000 rpm in top gear"
  min_turn_radius_m: "assumption: steering-lock limit of an FS car"
