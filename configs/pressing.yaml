# Paper-size finger-pressing data set: 3 depth levels × 50 trials = 150,
# 2 s each, physics at 1 ms, stored at ΔT = 10 ms.  SI units throughout (m, s, kg, N).
# Keys not given take the defaults of fuzzyjax.sim.pressing.config.PressingConfig.
trials:
  per_level: 50          # trials per depth level (shallow, medium, deep)
  duration: 2.0          # [s]
physics:
  dt: 0.001              # physics step [s]
  sample_dt: 0.01        # stored sample time ΔT [s] (a whole multiple of dt)
  solver_iterations: 8
  chunk_size: auto       # trials per compiled call: as many as fit the free memory (or an integer)
robot:
  mass_x: 2.0            # [kg] x carriage
  mass_y: 1.0            # [kg] y carriage
  mass_z: 0.5            # [kg] pressing stage
  finger_mass: 0.02      # [kg] finger below the F/T sensor
  tip_radius: 0.008      # [m]
  sensor_offset: 0.03    # [m] F/T site above the tip centre
  kp_xy: 20000.0         # [N/m] planar servo
  kp_z: 100000.0         # [N/m] pressing servo
  damping_ratio: 0.7
block:
  size_x: 0.12           # [m]
  size_y: 0.08           # [m]
  thickness: 0.02        # [m]
  scan_margin: 0.01      # [m]
material:                # F = s(x, y, pen) · [force_ref (pen/depth_ref)^exponent (1 + damping/force_ref · ṗen)]
  force_ref: 8.0         # [N] static force at depth_ref
  depth_ref: 0.003       # [m]
  exponent: 1.6
  damping: 200.0         # [N s/m] viscous coefficient at depth_ref
  friction: 1.0          # silicone rubber; >= 0.6 (lower chatters in soft pyramidal contact)
  stiffness_spread: 0.05 # per-trial log-normal σ
  damping_spread: 0.1
  relaxation: []         # Prony terms [[g_i, tau_i [s]], ...]: the static part relaxes by
                         # G(t) = 1 - Σg + Σ g exp(-t/tau) (fuzzyjax/sim/pressing/relaxation.py);
                         # [] is purely elastic. configs/pressing_relaxation.yaml uses
                         # [[0.12, 0.3], [0.08, 3.0]] (20 % in all, tau 0.3 s and 3 s): assumed values
                         # for a soft silicone: stress relaxation of EcoFlex 00-30 and Dragon Skin 10 is
                         # reported (Case, White & Kramer, Soft Robotics 2015, doi:10.1089/soro.2015.0002;
                         # Porte et al., Soft Robotics 2023, doi:10.1089/soro.2023.0004), but no Prony
                         # fit of theirs was at hand
field:                   # s(x, y) = 1 + amplitude sin(2πx/λx + φx) cos(2πy/λy + φy)
  amplitude: 0.3
  wavelength_x: 0.10
  wavelength_y: 0.12
  phase_x: 0.3
  phase_y: -0.4
inclusion:               # stiff inclusion, felt over its disc when deeper than `depth`
  center: [0.03, -0.01]
  radius: 0.012
  edge: 0.002
  depth: 0.0025
  transition: 0.0008
  gain: 1.5
pressing:
  depths: [0.0015, 0.003, 0.0045]   # [m] shallow, medium, deep (commanded)
  depth_jitter: 0.1                 # relative, uniform ±
  approach_height: 0.003            # [m]
  press_time: [0.3, 0.5]            # [s] uniform ranges, drawn per trial
  lift_time: [0.3, 0.5]
  scan_speed: [0.005, 0.04]         # [m/s]
  weave_amplitude: [0.0, 0.006]     # [m]
  weave_frequency: [0.5, 2.0]       # [Hz]
  wobble_amplitude: [0.0, 0.25]     # fraction of the depth
  wobble_frequency: [1.0, 3.0]      # [Hz]
# Sensing, applied after the physics (fuzzyjax/sim/pressing/sensing.py holds the model and the
# sources in full); configs/pressing_clean.yaml is this set with ideal kinematics and no drift.
sensor:                  # F/T reading = true + white noise + per-trial bias + per-trial drift · t
  noise_std: 0.05        # [N] white noise
  bias_std: 0.2          # [N] per-trial offset
  drift_std: 0.01        # [N/s] per-trial drift: strain-gauge F/T sensors (ATI Nano17/Mini40 class)
                         # shift their zero with temperature (ATI F/T DAQ manual 9620-05-DAQ,
                         # §3.3.2); the rate is assumed, no datasheet rate found
encoder:                 # measured x = round((x_true + noise) / resolution) · resolution
  noise_std: 5.0e-6      # [m] white, per sample and axis: half a count, assumed (transmission
                         # play, cable stretch, vibration between motor encoder and tip)
  resolution: 1.0e-5     # [m] linear-equivalent count (0: none); typical of motor-side encoders
                         # on cable/belt-driven manipulanda (2000 lines × 4 on a 12.7 mm capstan)
  velocity: difference   # backward difference of the measured x over ΔT (x(-1) = x(0), so v(0) = 0),
                         # then a 1st-order Butterworth low-pass; `exact`: the simulated velocity
  cutoff: 30.0           # [Hz] low-pass cutoff (null or 0: none; < 1/(2 ΔT) = 50 Hz); typical of
                         # 20–50 Hz velocity filters of haptic/rehabilitation robot controllers
