# Physical parameters of the E-sky Belt CPX on the 3-DOF gimbal rig (model core of heli_model_sim).
# Loaded by heli_model_sim.model_params.load_model_params (NOT a ROS params file).
#
# Frames: the thesis' body frame O_1 with its origin moved to the pivot (joint centre):
# x forward, y right, z DOWN (section 3.6, fig. 3.8). SI units throughout.
# The thesis gives no numeric values for the model (only its structure, sections 3.6 and 4.5),
# so apart from mass, the hover collective and the structure, every value below is an
# estimate; the comment says how it was obtained. "Tuned to 4.5" means: chosen, within a
# physically plausible range, so that the open-loop cases of section 4.5 behave as described
# there (src/heli_model_sim/test/test_open_loop.py checks them).

environment:
  g: 9.80665                      # m/s^2, standard gravity (heli_msgs_py.units.G0)
  air_density: 1.09               # kg/m^3, ISA density at ~1170 m (Brasilia, UnB), 25 C -> ~1.09
  earth_field_total_T: 2.34e-5    # T, approx. IGRF/WMM total intensity at Brasilia (~23.4 uT), estimate +-1 uT
  earth_field_inclination_deg: -21.0   # deg (NED: negative = field points up), approx. IGRF for Brasilia, estimate +-3 deg
  earth_field_declination_deg: -21.5   # deg east of true north, approx. IGRF for Brasilia, estimate +-2 deg
  rig_heading_deg: 0.0            # deg, azimuth of the rig x axis from true north; unknown in the thesis, assumed north

body:
  mass: 0.670                     # kg, thesis 3.1 (Belt CPX, 0.670 kg)
  # Pivot -> CG, body FRD (thesis l_cg, alpha_cg of eq. 3.31: l_cg = 5.18 mm, alpha_cg = 74.7 deg).
  # x: derived from the hover balance (thesis 4.5.2): m g x_cg = x_mr T_MR(U_col = 0.018315)
  #    = 0.030 m * 0.299425 N -> x_cg = 1.36714e-3 m (checked in test_open_loop.py).
  # z: estimate, CG 5 mm ABOVE the joint (rig nearly balanced); a CG above the joint makes level
  #    flight unstable as 4.5.2 describes; tuned to 4.5.2 (near-still for ~1 s, diverged by 3 s).
  cg: [0.00136714260, 0.0, -0.005]
  # Inertia about the CG [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] kg m^2: estimate from a mass breakdown of a
  # 650 mm, 0.67 kg heli (frame+motor+battery ~0.5 kg within +-8 cm, tail boom+tail rotor ~60 g at
  # 0.2-0.36 m; the flapping rotor is not rigidly attached so blades are excluded).
  inertia_cg: [0.0030, 0.0085, 0.0075, 0.0, 0.0, 0.0]
  # Moving gimbal parts about the pivot (acrylic stage ~80 g, 15x15 cm: m L^2/12 ~ 1.5e-4; upper
  # fork + cross of ABS ~20 g near the centre), diagonal, kg m^2. Estimate.
  rig_inertia: [1.5e-4, 1.5e-4, 2.5e-4]
  imu_position: [0.0, 0.0, 0.0]   # m, thesis 3.2: the SEN-10724 sits at the joint's centre of rotation

main_rotor:
  radius: 0.300                   # R, m: Belt CPX main rotor diameter ~600 mm (manufacturer spec), estimate
  chord: 0.032                    # c, m: blade chord ~32 mm (wooden/plastic stock blades), estimate
  blades: 2                       # B, two-bladed teetering head with flybar (thesis 3.1, fig. 3.1)
  lift_slope: 5.7                 # a, 1/rad: ~0.9 * 2 pi, typical blade lift-curve slope (Koo & Sastry use 5.7 class values)
  speed: 230.0                    # Omega, rad/s (~2200 rpm head speed, typical for the Belt CPX), estimate
  # Pivot -> main hub, body FRD: 0.20 m above the joint (rotor ~20 cm above the stage), 30 mm
  # ahead of it. Estimate; thesis l_mr, alpha_mr of eq. 3.23 (l_mr = 0.202 m, alpha_mr = 81.5 deg).
  hub: [0.030, 0.0, -0.200]
  # Drag torque Q = A T^1.5 + B (eq. 3.26, Koo & Sastry form). A from momentum theory:
  # Q_i = T v_i / Omega = T^1.5 / (Omega sqrt(2 rho pi R^2)) -> 5.538e-3.
  drag_a: 5.538e-3
  # B: profile drag at zero pitch, Q0 = rho A (Omega R)^3 sigma Cd0 / (8 Omega) with sigma = 0.068,
  # Cd0 = 0.01 -> 0.0374 N m (blade-element estimate).
  drag_b: 0.0374
  # K_beta, N m/rad (Mettler's hub spring; the thesis has none): the teetering head's damper rubbers,
  # estimate; tuned to 4.5.4 (without it the tilted drag torque -Q n makes U_lon roll more than pitch).
  hub_stiffness: 0.05
  # Parts rigidly spinning with the shaft (main gear ~4.5e-6, hub + grips ~3.4e-6, motor armature
  # reflected through the gear ratio) ~1e-5 kg m^2 -> h = 2.3e-3 N m s gyroscopic momentum
  # (erratum 8). Estimate; tuned to 4.5.4 (U_lon -> mostly pitch).
  # (The blades' and flybar's own gyroscopic stiffness is the -q/-p term of the flapping equations.)
  spin_inertia: 1.0e-5
  hover_collective: 0.018315      # U_col balancing gravity torque at level, thesis 4.5.2 (erratum 12)
  # Blade stall: the blade-element thrust of eq. 3.15a is linear in the collective pitch U_col (rad)
  # only up to the stall angle of the blade section; beyond it the lift stops growing. 12 deg is the
  # usual stall angle of thin symmetric sections at model-rotor Reynolds numbers (~1e5). Estimate.
  # The model holds the thrust at T(+-stall_pitch) for larger |U_col| (keeps the core finite).
  stall_pitch_deg: 12.0

tail_rotor:
  # Pivot -> tail hub, body FRD: 0.36 m behind the joint (650 mm fuselage), 3 mm above it.
  # z tuned to 4.5.2/4.5.3: the tail thrust's small roll torque is what U_lat = 0.0075 trims.
  hub: [-0.360, 0.0, -0.003]
  # Largest tail thrust either way (tail blades on their pitch stops), N. Hover needs Q/0.36 m ~ 0.11 N;
  # small tail rotors have a large margin for yaw manoeuvres: estimate ~14x -> 1.5 N. The heading hold
  # plus U_ped (eq. 3.19, erratum 10) is clamped to it.
  thrust_max: 1.5

flapping:
  # Mettler's form (erratum 7): tau_f b1c' = -tau_f q - b1c + A_lon U_lon + A_c c, etc.
  tau_f: 0.05                     # s, main rotor flapping time constant; Mettler's identified small rotorcraft ~0.04-0.05 s
  tau_s: 0.30                     # s, flybar time constant; Mettler's identified flybar time constants ~0.3 s
  A_lon: 0.15                     # rad/unit, direct longitudinal cyclic gain, order of Mettler's R-50 values; tuned to 4.5.3/4.5.4
  A_c: 0.8                        # rad/rad, flybar -> rotor (Bell-Hiller mixing), order of Mettler's values
  B_lat: 0.15                     # rad/unit, direct lateral cyclic gain (as A_lon)
  B_d: 0.8                        # rad/rad, flybar -> rotor lateral (as A_c)
  C_lon: 0.15                     # rad/unit, cyclic -> flybar longitudinal, estimate
  D_lat: 0.15                     # rad/unit, cyclic -> flybar lateral, estimate
  # Mechanical stop of the teetering head: a cyclic that would flap the rotor past it has no
  # further effect (U_lat, U_lon are cut where B_lat U_lat, D_lat U_lat, A_lon U_lon, C_lon U_lon
  # reach it: |U| <= 1.75 here). Estimate: ~15 deg, about twice the flapping of the full
  # servo travel (B_lat x 1 = 8.6 deg). The rate-induced lag (-tau q) is not clipped.
  stop_deg: 15.0

friction:
  # Per body axis [roll, pitch, yaw], eq. 3.33 with the sign fixed (erratum 11):
  # tau = -(k tanh(w / smoothing) + mu w). ABEC7 8 mm bearings (roll/pitch), 30 mm linear bearing (yaw).
  coulomb: [2.0e-4, 2.0e-4, 5.0e-4]    # N m, estimate (small ball bearings ~1e-4..1e-3 N m)
  viscous: [2.0e-3, 2.0e-3, 4.0e-3]    # N m s/rad, estimate (gives a lightly damped pendulum, fig. 4.6)
  coulomb_smoothing: 0.01              # rad/s, width of the smoothed sign (keeps RK4 at 2 ms stable), modelling choice
