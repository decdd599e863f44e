# Characterisation scene: a USI-like twin camera on the lab bench and under the sky, with the
# sensor numbers of the seed (chapter 2, TWIN-NOTES) planted so that `skycast characterise`
# can be checked against them. `skycast twin generate configs/twin/characterise.yaml
# --start 2014-05-13 --out LAB_DIR` writes the stacks as a lab would (16-bit PNG frames named
# <exposure in ms>ms_<repeat>.png) plus truth.json; see docs/CHARACTERISATION.md.
kind: characterisation
id: usi-lab
description: USI-like camera (KAI-04022-like sensor) characterised as in seed section 2.5
site:
  id: twin-lab
  name: UC San Diego (synthetic lab and roof)
  latitude: 32.8801
  longitude: -117.2340
  altitude_m: 120
seed: 2014
camera:
  id: lab-usi
  kind: usi
  image_size: [256, 256]
  projection: equisolid
  base_exposure_s: 0.003
  bayer_pattern: RGGB
sensor:
  gain_counts_per_e: 0.174        # seed 2.5.6
  full_well_e: 23600              # TWIN-NOTES
  read_noise_counts: 3.6          # 61 dB single exposure
  bias_halves_counts: [38.0, 42.0]
  bias_column_sigma_counts: 1.5
  bias_pixel_sigma_counts: 0.5
  prnu_sigma: 0.01
  half_gain_ratio: 1.012          # the A/D halves' gain imbalance (seed 2.5.3)
  dark_current_e_per_s: 25.0      # at 25 deg C
  dark_current_spread: 0.3
  reference_temperature_c: 25.0
  temperature_c: 25.0
  dark_doubling_c: 9.0            # KAI-04022 (seed 2.5.1)
  hot_pixel_fraction: 0.001
  hot_pixel_rate_e_per_s: 2000.0
  hot_pixel_nonlinear_fraction: 0.5
  nonlinearity:                   # d(s): gain deficit at low signal, compression near the well
    low_amplitude: 0.10
    low_scale_counts: 120
    high_amplitude: 0.02
    high_knee_counts: 4055
    high_width_counts: 800
  colour_matrix:                  # camera channels from scene RGB (cross-talk, rows sum to 1)
    - [0.80, 0.15, 0.05]
    - [0.08, 0.84, 0.08]
    - [0.04, 0.20, 0.76]
stray_light:
  level: 0.12                     # seed 2.5.7: +12 % on average
dark:                             # seed 2.5.2: 25 times from 1 ms to 2 s, ten repeats
  repeats: 10
  exposure_times_ms: [1, 1.37, 1.88, 2.58, 3.54, 4.86, 6.66, 9.14, 12.5, 17.2, 23.6, 32.3,
                      44.4, 60.9, 83.5, 115, 157, 216, 296, 406, 557, 764, 1048, 1438, 2000]
flat:                             # integrating sphere, white light; 0.05 ms is nearly dark
  repeats: 10
  radiance_w_m2_sr: 50.0
  colour: [0.85, 1.0, 0.75]
  exposure_times_ms: [0.05, 0.3, 0.39, 0.51, 0.66, 0.85, 1.1, 1.43, 1.86, 2.42, 3.14, 4.08,
                      5.3, 6.88, 8.93, 11.6, 15.1, 19.6, 25.4, 33.0, 42.9, 55.7, 72.3, 93.9,
                      122]
linearity:                        # seed 2.5.4: a steady overcast; times a factor sqrt(2) apart
  time_utc: "2014-05-14T01:30:00Z"  # (the sky spans less than a factor 2 of radiance); late in
  repeats: 5                        # the day, so integration is long and smear negligible
  exposure_times_ms: [0.2, 0.2828, 0.4, 0.5657, 0.8, 1.131, 1.6, 2.263, 3.2, 4.525, 6.4,
                      9.051, 12.8, 18.1, 25.6, 36.2, 51.2, 72.41, 102.4, 144.8]
  layers:
    - {id: stratus, base_height_m: 800, cover_fraction: 1.0, optical_depth: 12.0,
       optical_depth_spread: 0.1, texture_scale_m: 4000, velocity_ms: [0.0, 0.0],
       grid_size: 256, grid_spacing_m: 50, seed: 5}
  aerosol: {haze: 0.2, stray_light: 0.0}
hdr:                              # seed 2.5.6: the camera's bracket (3, 12, 48 ms) repeated
  time_utc: "2014-05-13T19:30:00Z"
  repeats: 10
  layers:
    - {id: cumulus, base_height_m: 1400, cover_fraction: 0.4, optical_depth: 14,
       texture_scale_m: 3000, velocity_ms: [6.0, 3.0], grid_size: 512, grid_spacing_m: 25,
       seed: 1}
  aerosol: {haze: 0.15, stray_light: 0.0}
stray:                            # seed 2.5.7: clear day, hand-held shade over the sun
  time_utc: "2014-05-13T18:00:00Z"
  repeats: 2
  shade_radius_deg: 6.0
  aerosol: {haze: 0.15, stray_light: 0.0}
colour:                           # ColorChecker chart under uniform white light
  repeats: 2
  white_radiance_w_m2_sr: 40.0
sky:                              # timed brackets for the ingest comparison
  times_utc: ["2014-05-13T19:00:00Z", "2014-05-13T19:10:00Z", "2014-05-13T19:20:00Z"]
  layers:
    - {id: cumulus, base_height_m: 1400, cover_fraction: 0.4, optical_depth: 14,
       texture_scale_m: 3000, velocity_ms: [6.0, 3.0], grid_size: 512, grid_spacing_m: 25,
       seed: 1}
  aerosol: {haze: 0.15, stray_light: 0.0}
