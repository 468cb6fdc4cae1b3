# Default tail of tail_buffet_ros: an isolated, root-clamped trapezoidal fin plate with nine
# pairs of PIC141 piezo patches bonded on both faces (the setting of [1], Sections II and VI,
# with the layout of `tail-buffet layout`).
# Units: SI (m, Pa, kg/m^3, Hz, V); angles in degrees. Axes: x chordwise aft, y spanwise from the
# clamped root (y = 0), z normal to the plate.
description: >-
  Default fin: 0.50 m root chord, 0.25 m tip chord, 0.50 m span, 30 deg leading-edge sweep,
  3 mm plate, nine pairs of 0.5 mm PIC141 patches (both faces) in a 3 x 3 layout over the
  root quarter of the span.

geometry:
  root_chord: 0.50
  tip_chord: 0.25
  span: 0.50
  sweep_le_deg: 30.0
  thickness: 0.003          # host plate; thinner plates lose more to buffet than they gain in authority

# Host material of [1], Section VI (called aluminium there, with these values).
material:
  E: 40.0e9
  nu: 0.33
  rho: 2765.0

# In-plane elements of the host, as in [1] (28 x 28); one quadratic element through the thickness.
mesh:
  n_chord: 28
  n_span: 28

# PIC141 of [1], Eqs. (64)-(66), in ANSYS Voigt order [xx, yy, zz, xy, yz, xz]; poled along z.
# Density: PI Ceramic datasheet value for PIC1xx hard PZT (7.8 g/cm^3); [1] does not give it.
piezo:
  name: PIC141
  thickness: 0.0005
  rho: 7800.0
  voigt_order: ansys
  stress_form:
    c_E:                    # Pa, Eq. (64)
      - [12.4e10, 7.0e10, 7.4e10, 0.0, 0.0, 0.0]
      - [7.0e10, 12.4e10, 7.4e10, 0.0, 0.0, 0.0]
      - [7.4e10, 7.4e10, 13.0e10, 0.0, 0.0, 0.0]
      - [0.0, 0.0, 0.0, 2.8e10, 0.0, 0.0]
      - [0.0, 0.0, 0.0, 0.0, 2.9e10, 0.0]
      - [0.0, 0.0, 0.0, 0.0, 0.0, 2.9e10]
    e:                      # C/m^2, Eq. (65), rows in ANSYS order, columns (x, y, z)
      - [0.0, 0.0, -4.2]
      - [0.0, 0.0, -4.2]
      - [0.0, 0.0, 19.6]
      - [0.0, 0.0, 0.0]
      - [0.0, 13.8, 0.0]
      - [13.8, 0.0, 0.0]
    eps_S:                  # F/m, Eq. (66)
      - [13.281e-9, 0.0, 0.0]
      - [0.0, 13.281e-9, 0.0]
      - [0.0, 0.0, 11.510e-9]

# Nine bimorph pairs (each one command channel driving a patch on both faces), 3 x 3 over the
# root quarter of the span and 0.03-0.97 of the chord: the best layout of `tail-buffet layout`
# within 25 % added mass (0.378 kg of patches on a 1.555 kg fin: 24.3 %), the paper's nine-patch
# structure kept. Measured (dlqg, 3 sigma <= 600 V on the sampled loop, stable on the 12-mode
# spillover plant): this layout 62.4 % rms reduction at A with per-patch budgets (53.2 % with one
# weight); the one-face layout of [1]'s setting
# (0.08-0.81 chord, rows to y = 0.19 m, 14.1 % added mass) 39.1 %. Chordwise edges are fractions
# of the local chord; spanwise edges in metres. Numbering: P1-P3 root row (LE to TE), P4-P6
# middle row, P7-P9 outer row (the actuator numbering of Figs. 9-11 of [1]).
patches:
  - {name: P1, chord_start: 0.03, chord_end: 0.33, y_start: 0.0000, y_end: 0.0383, face: both}
  - {name: P2, chord_start: 0.35, chord_end: 0.65, y_start: 0.0000, y_end: 0.0383, face: both}
  - {name: P3, chord_start: 0.67, chord_end: 0.97, y_start: 0.0000, y_end: 0.0383, face: both}
  - {name: P4, chord_start: 0.03, chord_end: 0.33, y_start: 0.0433, y_end: 0.0817, face: both}
  - {name: P5, chord_start: 0.35, chord_end: 0.65, y_start: 0.0433, y_end: 0.0817, face: both}
  - {name: P6, chord_start: 0.67, chord_end: 0.97, y_start: 0.0433, y_end: 0.0817, face: both}
  - {name: P7, chord_start: 0.03, chord_end: 0.33, y_start: 0.0867, y_end: 0.1250, face: both}
  - {name: P8, chord_start: 0.35, chord_end: 0.65, y_start: 0.0867, y_end: 0.1250, face: both}
  - {name: P9, chord_start: 0.67, chord_end: 0.97, y_start: 0.0867, y_end: 0.1250, face: both}

# Velocity sensors s1-s4 (z-velocity, Eqs. 57-58) and response monitoring point A (Fig. 7 of [1]).
# Sensors near the leading and trailing edges at half span and near the tip see both bending and
# torsion. `tail-buffet placement` (greedy over a 3 x 4 planform grid) reaches the same tuned sof
# reduction with its best four points as with these (35.6 % either way): at +-600 V the voltage
# limit, not the sensing, bounds the reduction, so the placement is kept. A sits at the tip
# trailing edge, where buffet deflection is largest.
sensors:
  - {name: s1, x: 0.22, y: 0.25}
  - {name: s2, x: 0.48, y: 0.25}
  - {name: s3, x: 0.30, y: 0.45}
  - {name: s4, x: 0.51, y: 0.45}
monitor: {name: A, x: 0.5386, y: 0.50}

# Rayleigh damping (Eq. 8): 2 % at two frequencies near modes 1 and 6.
damping:
  ratios: [0.02, 0.02]
  frequencies_hz: [10.0, 100.0]

modal:
  n_modes: 6
  n_modes_computed: 16

# Motion-induced aerodynamics (Section III of [1]): doublet-lattice GAFs and their rational
# approximation. Flight condition of [1], Section VI: V = 50 m/s, M = 0 (sea-level air).
aero:
  airspeed: 50.0
  mach: 0.0
  air_density: 1.225
  # b_R of k = omega b_R / V; omitted: half the mean chord (0.1875 m).
  # The clamped root stands on the fuselage (or a tunnel wall), which the flow cannot cross: it is
  # modelled as a reflection plane with an explicit mirror-image panel grid.
  reflection_plane: true
  # 16 x 12 panels: chordwise boxes of 0.016-0.031 m, below 0.08 V / f at the 6th mode (145 Hz).
  panels: {n_chord: 16, n_span: 12}
  # [1] uses 20 points in [0.001, 1.0]; at 50 m/s that reaches only 42 Hz (mode 2). k_max: auto
  # is 1.25 x the highest retained mode's k at speed_min (auto: the airspeed): mode 6 (145 Hz) has
  # k = 3.42 at 50 m/s, so k_max = 4.27; 24 log-spaced points. A fixed k_max that leaves a mode
  # out is reported as a warning.
  reduced_frequencies: {k_min: 0.001, k_max: auto, n: 24, spacing: log, speed_min: auto}
  # Karpel's minimum-state form with 4 lag roots (4 aerodynamic states), exact at k = 0; more lags
  # (up to max_lag) are taken until the weighted fit error is at most tolerance (2 %).
  rfa: {method: minimum_state, n_lag: 4, match_k0: true, study_max_lag: 8, tolerance: 0.02,
        max_lag: 12}
  # Airspeeds of the stability sweep (root locus, flutter and divergence speeds).
  sweep: {v_min: 2.0, v_max: 250.0, n: 125}

# Random buffet loads (Section IV of [1]): cross-PSD of the normal forces at key points of the
# rigid fin, its POD and rational colorizing filters driven by unit white noise.
# Convention: two-sided PSDs in rad/s (variance = integral / 2 pi).
buffet:
  source: synthetic          # or: file (a measured S_FF, see tail_buffet_ros/buffet/psd_file.py)
  # file: measured_sff.npz   # path relative to this YAML
  points: {n_chord: 4, n_span: 4}       # 16 key points, each with its tributary area
  synthetic:
    shape: bandpass          # second-order band-pass pressure spectrum (vonkarman: -5/3 decay)
    cp_rms: 0.1              # rms buffet pressure / dynamic pressure
    # Peak at n = f c_ref / V = 0.6, inside the 0.5-0.9 range of burst-vortex buffet, with c_ref
    # the mean chord of the wing whose vortices buffet the fin (1.2 m): f_p = 25 Hz, between
    # mode 1 (10.6 Hz) and mode 3 (52 Hz), next to mode 2 (34 Hz). On the fin's own mean chord
    # (0.375 m) the same peak is n = 0.19.
    peak_frequency_parameter: 0.6
    reference_chord: 1.2
    bandwidth: 0.5           # damping ratio of the band-pass shape (a broad peak)
    # Davenport decay constants: correlation length V / (c f) = 0.67 m at the peak, larger than
    # the fin: large-scale, partly coherent vortex-wake pressures.
    coherence: {chordwise: 3.0, spanwise: 3.0}
    # Convective phase exp(-i w dx / U_c) is available (convection_speed_ratio = U_c / V) but off:
    # rational filters need high orders to follow its delays over the whole band (order 8 still
    # leaves 8.5 % error at U_c = 0.7 V).
    convection_speed_ratio: null
  band_hz: [0.5, 200.0]      # covers the six retained modes (up to 145 Hz)
  n_frequencies: 400
  energy_fraction: 0.99      # POD modes kept: the smallest set with 99 % of the band energy
  filter_order: 4            # degree of each filter's denominator a_i(s)

# Controllers (Section V of [1]): designed on the plant of Eqs. (54)-(58) with Q = C_A^T C_A and
# R = rho I; rho is tuned for the largest rms reduction at A with 3 sigma of every patch voltage
# within the limit (see tail_buffet_ros/control_design/tuning.py).
control:
  # suboptimal (the paper's), sof, lqg (continuous design), dlqg (the LQG of the sampled loop
  # with its one-sample delay: on a large layout 79 % where the sampled continuous LQG gave 49 %),
  # rdlqg (the dlqg made robust over `uncertainty` below: this tail's flagship), lqr (full
  # state), off. Every design is held to `requirements` below: the dlqg keeps them only at
  # 40 % (its voltage-limited design, 62 %, has a 3.3 dB gain margin), the rdlqg at 60 %.
  controller: rdlqg
  # per_patch: R = rho diag(s), every patch's 3-sigma budget spent (this tail: 62.4 % rms
  # reduction at A against 53.2 % with one weight for all, R = rho I: shared).
  voltage_budgets: per_patch
  voltage_limit: 600.0       # +-600 V, as in [1]
  # The amplifiers' slew rate (V/s), null: not limited. Commands never change faster.
  slew_rate_limit: null
  # Velocity-sensor noise intensity, (m/s)^2 s: 0.01 m/s rms per sample at 1 kHz. The sampled
  # plant (simulate, the plant node) adds it to every sensor sample, and the Kalman filters are
  # designed for it.
  sensor_noise: 1.0e-7
  # The LQG controller keeps the balanced states with Hankel singular values above this fraction
  # of the largest (0: full order). Default tail: 24 of 72 states, the same rms within 0.1 %.
  lqg_hsv_tolerance: 1.0e-4
  rho_grid: {min: 1.0e-13, max: 1.0e-6, n: 22}
  # What a design must keep besides the voltage limit, on the sampled loop that runs: the margins
  # of a flight system (MIL-F-9490D, MIL-A-8870C) and stability over the uncertainty set's
  # corners with the retained and with twice the modes. enforce: the tuner takes lighter control
  # until they hold (false: only reported).
  requirements:
    gain_margin_db: 6.0          # common-mode (every patch at once), each way
    disk_margin_db: 6.0          # simultaneous disk margin at the plant input (+-36.9 deg)
    loop_gain_margin_db: 6.0     # loop-at-a-time disk margins at the plant input
    loop_phase_margin_deg: 45.0
    max_spectral_radius: 0.999   # of the sampled loop, at every corner of the set
    enforce: true
  # The rdlqg: its Kalman filter carries the state-dependent noise of these parameters' errors
  # (rms over the uncertainty set, persistence correlation_time_s), and its cost weights the
  # voltages below shaping_hz (a first-order low-pass) shaping_weight times more (the
  # quasi-static loop, which the velocity sensors cannot see, limited the dlqg's margins) and
  # those above rolloff_hz rolloff_weight times more (the modes the model leaves out: without,
  # the disk margin with twice the modes was 2.1 dB at 173 Hz). Chosen on this tail among
  # tau 0.15-0.45 s, weights 6-15 and 2-5 as the best reduction at the voltage limit that keeps
  # every requirement with slack (+-6.5 dB against 6).
  robust:
    correlation_time_s: 0.45
    parameters: [stiffness_scale]
    shaping_hz: 1.0
    shaping_weight: 8.0
    rolloff_hz: 100.0
    rolloff_weight: 3.0

simulation:
  rate_hz: 1000.0            # controller and plant sample rate
  duration_s: 20.0
  settle_s: 2.0              # start-up transient left out of the statistics
  seed: 1
  delay_samples: 1           # one-sample computation delay, as in the ROS loop
  # Twin tails (tail-buffet sil --tails left,right): the coherence of the two fins' buffet
  # loads, at every frequency; 0: independent, 1: the same load (one vortex on both fins).
  fin_coherence: 0.0

# The model errors a design must tolerate (factors on the nominal model, each range holding 1):
# the tuner holds every design to control.requirements at the corners of stiffness, damping,
# actuator and airspeed; `tail-buffet clearance` checks it over the whole set and the envelope.
uncertainty:
  stiffness_scale: [0.9, 1.1]    # modal stiffness: natural frequencies -5 % to +5 %
  damping_scale: [0.7, 1.3]      # structural damping ratios
  actuator_scale: [0.7, 1.4]     # every patch at once (piezo batch, temperature, bond)
  patch_scale: [0.9, 1.1]        # each patch on its own, on top
  sensor_scale: [0.95, 1.05]     # each velocity sensor's gain on its own
  airspeed_scale: [0.9, 1.1]     # 45-55 m/s
  spillover_factor: 2            # the spillover plant: twice the retained modes
