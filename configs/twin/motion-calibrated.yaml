# Broken cumulus that grow and decay on the minutes scale under a slow deck: the twin's hard
# motion scene (issue "real skies", docs/MOTION.md "A twin as hard as real skies"). Cumulus at
# 1500 m moving at (5, 2) m/s live 15 min, 30 % of their variance in cells that live 5 min
# (cumulus life cycles; CloudLayer.fragments), under a nearly still deck at 4000 m (cover 0.45)
# that lives two hours. Started from the folder case `calibrated` of bench/motion_curves.py;
# the fragment share and life and the deck's cover were then set (three tries, on the truth
# persistence only, never on any method's score) so that the truth masks lose agreement under
# persistence like the held-out real day's masks (0.864 / 0.822 / 0.769 / 0.739 at
# 1 / 2 / 5 / 10 min). One hour and 10 minutes at 30 s; same site and camera as
# motion-cumulus.yaml. `python bench/twin_hardness.py` prints its curves.
id: motion-calibrated
description: short-lived cumulus under a slow deck (cumulus life cycles; the hard motion scene)
site:
  id: twin-ucsd
  name: UC San Diego (synthetic twin)
  latitude: 32.8801
  longitude: -117.2340
  altitude_m: 120
cadence_s: 30
start_hour_utc: 18.0
hours: 1.1667
min_sun_elevation_deg: 10
seed: 20140103
cameras:
  - id: usi1
    kind: usi
    position_enu_m: [0.0, 0.0, 0.0]
    image_size: [320, 320]
    projection: equisolid
    rotation_deg: 2.0
    tilt_deg: 0.6
    tilt_azimuth_deg: 140.0
    radial_k: [0.0, -0.004]
    base_exposure_s: 0.003
layers:
  - id: cumulus
    base_height_m: 1500
    cover_fraction: 0.35
    optical_depth: 14
    texture_scale_m: 2000
    inner_scale_m: 200
    velocity_ms: [5.0, 2.0]
    evolution_timescale_s: 900
    fragments: {share: 0.3, lifetime_s: 300, outer_scale_m: 800}
    grid_spacing_m: 25
    grid_size: 1024
    seed: 21
  - id: deck
    base_height_m: 4000
    cover_fraction: 0.45
    optical_depth: 8
    texture_scale_m: 2800
    inner_scale_m: 200
    velocity_ms: [0.3, 0.1]
    evolution_timescale_s: 7200
    grid_spacing_m: 25
    grid_size: 1024
    seed: 22
aerosol:
  linke_turbidity: 3.0
  haze: 0.15
  stray_light: 0.12
ceilometers:
  - {id: ceil1, position_enu_m: [0.0, 0.0, 0.0]}
