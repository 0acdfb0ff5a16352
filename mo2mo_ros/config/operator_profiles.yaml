# Skill profiles of the synthetic operator (mo2mo_ros.operator). Plain YAML, not ROS
# parameters: the operator node reads a profile by name.
#
# The hand is an impedance to a planned path:
#   hand_force = K_h (p_plan - x) + D_h (v_plan - v) + [0, 0, -press_force_plan]
# so every feature below is a feature of the plan (path, timing, feed-forward down-force).
# Each one is measurable on a plan or on a recorded motion with
# operator_model.features.measure_features(); the key it shows up under is given as "-> key".
#
# The two profiles differ the way the paper (and calligraphy teaching) describes experts: the expert
# presses into strokes and varies the pressure, ends strokes with tome / hane / harai, and moves at a
# confident, smooth pace, and keeps the model's proportions on average, while placing, sizing and
# slanting each trial a little differently, as people do (shape: trial_*); the non-expert writes slower and unevenly, with flat pressure, weak stroke endings, tremor and
# hesitations, and with *systematic* shape errors (proportions and slant off, harai cut short,
# hane a stub) on top of a larger trial-to-trial jitter. Only the systematic part of the skill gap
# can be learned from demonstrations: random jitter is different in every trial.
# Units: SI (m, s, N, N/m, N s/m).

profiles:
  expert:
    description: Trained calligrapher, writes 永 in about 7.5-8 s (rest to rest).
    pace:
      stroke_speed_mps: 0.095        # brush speed on the steady part of a stroke -> mean_stroke_speed_mps
      travel_speed_mps: 0.15         # mean speed of pen-up moves between strokes
      unevenness_cv: 0.04            # slow random speed modulation within strokes -> pace_unevenness_cv
      unevenness_wavelength_m: 0.06  # its spatial scale: at stroke speed a slow (~1-2 Hz) surge, well below tremor
      ramp_fraction: 0.12            # fraction of a stroke spent accelerating from / decelerating to rest
      corner_speed_factor: 0.45      # speed at a corner (turn) relative to the steady speed
      trial_pace_cv: 0.08            # trial-to-trial variation of the overall pace (seeded)
      hover_pause_s: [0.05, 0.10]    # pause above the paper before each stroke (uniform range)
      rest_hold_s: 0.2               # still at rest before starting and after returning
    pressure:
      level_n: 1.5                   # pressure level of a stroke body -> pressure_mean_n
      shape_gain: 1.0                # share of the character's nominal pressure shape applied (0 flat, 1 full)
      noise_n: 0.06                  # slow random variation within strokes -> pressure_within_stroke_std_n
      entry_press_n: 0.45            # kihitsu: extra press as the brush is set down, decaying into the stroke
      entry_press_s: 0.10            # time to build up the down-force after touchdown
      corner_press_n: 0.6            # re-press at a corner
      trial_level_cv: 0.10           # trial-to-trial variation of the level (seeded)
      min_n: 0.3                     # down-force never drops below this while the stroke body is drawn
      max_n: 3.0                     # ... nor above this
    endings:
      tome:                          # stop and press -> tome_end_press_ratio
        dwell_s: 0.22                #   time the brush rests at the end of the stroke
        extra_press_n: 0.4           #   additional down-force while it rests
      hane:                          # flick with lift -> hane_lift_speed_mps
        gather_s: 0.08               #   brief stop before the hook, gathering the brush (below the hesitation threshold)
        gather_press_n: 0.4          #   extra press while gathering
        flick_speed_mps: 0.13        #   brush speed along the hook
        flick_lift_start: 0.75       #   fraction of the hook drawn before the brush leaves the paper
        end_press_n: 0.10            #   down-force the flick tapers to
      harai:                         # sweep with tapering force -> harai_taper_slope_n_per_s, harai_end_force_ratio
        taper_fraction: 0.35         #   final fraction of the stroke over which the force tapers
        end_press_n: 0.12            #   down-force at the tip of the sweep
        speed_factor: 1.3            #   the sweep speeds up rather than slowing into a stop
        lift_start: 0.95             #   fraction of the stroke drawn before the brush leaves the paper
    lift:
      hover_height_m: 0.008          # pen-up height between strokes
      touchdown_s: 0.12              # descent from hover onto the paper
      liftoff_s: 0.08                # rise from the paper to hover -> hane_lift_speed_mps (fast lift)
      release_s: 0.04                # down-force release before a straight (tome) lift
    tremor:                          # physiological tremor, band 6-12 Hz -> tremor_rms_mm
                                     # (the metric has a floor of ~0.1 mm on 永: quick short strokes
                                     #  have path content in the band themselves)
      amplitude_m: 0.00003           # in x and y of the hand's planned position
      frequency_hz: 9.0
      force_amplitude_n: 0.01        # in the down-force
    hesitation:                      # stop in the middle of a stroke, brush on the paper -> hesitation_count
      count: [0, 0]                  # per character (uniform integer range)
      duration_s: [0.3, 0.6]
    shape:
      jitter: 0.008                  # per-trial displacement of each control point (normalised box units)
      scale_cv: 0.03                 # per-trial size variation
      # trial-to-trial layout (operator_model.planner.trial_layout): people never write a
      # character the same way twice, experts included (though more consistently than a
      # beginner: consistency is part of the skill); the skill features (endings, pressure
      # shape, pace) stay
      trial_offset_m: 0.0015         # std of the placement on the paper, per axis [m]
      trial_aspect_cv: 0.03          # width / height ratio, log-normal at constant area
      trial_slant_sd: 0.02           # extra shear x += s * (y - 0.5) of this trial
      # systematic shape (the same in every trial; an expert writes the model's proportions):
      # (operator_model.planner.systematic_shape; measured as repeatable offsets of stroke_endpoints())
      width_factor: 1.0              # x extent relative to the model (about the box centre)
      height_factor: 1.0             # y extent relative to the model
      slant: 0.0                     # shear x += slant * (y - 0.5): > 0 verticals lean right at the top
      harai_length_factor: 1.0       # share of a harai's sweep (after its last corner) drawn
      hane_length_factor: 1.0        # share of the hane's hook drawn
    impedance:                       # hand impedance to the planned path (HandImpedance)
      stiffness_n_per_m: [500.0, 500.0, 400.0]
      damping_ns_per_m: [25.0, 25.0, 20.0]
      max_force_n: 15.0              # a hand does not push harder than this on a brush

  non_expert:
    description: Beginner copying the same model, writes 永 in about 11-13.5 s (rest to rest).
    pace:
      stroke_speed_mps: 0.075
      travel_speed_mps: 0.15
      unevenness_cv: 0.25            # the pace surges and drags
      unevenness_wavelength_m: 0.04
      ramp_fraction: 0.12
      corner_speed_factor: 0.7       # turns corners without slowing much (no re-press either)
      trial_pace_cv: 0.10
      hover_pause_s: [0.1, 0.25]     # looks back at the model between strokes
      rest_hold_s: 0.2
    pressure:
      level_n: 1.0                   # about 1 N, flat
      shape_gain: 0.15               # hardly follows the pressure shape of a stroke
      noise_n: 0.04
      entry_press_n: 0.05
      entry_press_s: 0.15
      corner_press_n: 0.0
      trial_level_cv: 0.10
      min_n: 0.3
      max_n: 3.0
    endings:
      tome:                          # barely stops, no press
        dwell_s: 0.05
        extra_press_n: 0.0
      hane:                          # hook drawn slowly on the paper, lifted afterwards
        gather_s: 0.0
        gather_press_n: 0.0
        flick_speed_mps: 0.03
        flick_lift_start: 1.0        # the whole hook stays on the paper: no flick
        end_press_n: 1.0
      harai:                         # stops with the brush down: a blunt end
        taper_fraction: 0.05
        end_press_n: 0.8
        speed_factor: 0.9
        lift_start: 1.0
    lift:
      hover_height_m: 0.012
      touchdown_s: 0.15
      liftoff_s: 0.20                # slow, cautious lift
      release_s: 0.06
    tremor:
      amplitude_m: 0.0002
      frequency_hz: 8.0
      force_amplitude_n: 0.06
    hesitation:
      count: [2, 3]
      duration_s: [0.25, 0.45]
    shape:
      jitter: 0.015
      scale_cv: 0.05
      trial_offset_m: 0.003
      trial_aspect_cv: 0.04
      trial_slant_sd: 0.03
      # Systematic errors, the same in every trial (what a teacher corrects; random jitter is not):
      width_factor: 1.08             # spreads the character sideways ...
      height_factor: 0.92            # ... and squats it: proportions off
      slant: 0.06                    # verticals lean right at the top (the tate is not upright)
      harai_length_factor: 0.8       # sweeps cut short (stopped, blunt) instead of swept out
      hane_length_factor: 0.35       # the hook is a stub: the hane is all but missing
    impedance:
      stiffness_n_per_m: [400.0, 400.0, 300.0]
      damping_ns_per_m: [20.0, 20.0, 15.0]
      max_force_n: 15.0
