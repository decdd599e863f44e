# Tuning day of the cloud-detection thresholds (docs/DETECT.md): like detect-thin-cirrus.yaml with
# other layer seeds, cover and optical depth; rendered on other dates than the acceptance days,
# so that the thresholds are not chosen on the days they are scored on. 300 s (19 times).
id: detect-tune-thin-cirrus
description: tuning day, thin cirrus veil with a few small cumulus (cloud detection
  thresholds)
site:
  id: twin-ucsd
  name: UC San Diego (synthetic twin)
  latitude: 32.8801
  longitude: -117.234
  altitude_m: 120
cadence_s: 300
start_hour_utc: 18.0
hours: 1.5
min_sun_elevation_deg: 10
seed: 20140202
cameras:
- id: usi1
  kind: usi
  position_enu_m:
  - 0.0
  - 0.0
  - 0.0
  image_size:
  - 320
  - 320
  projection: equisolid
  rotation_deg: 2.0
  tilt_deg: 0.6
  tilt_azimuth_deg: 140.0
  radial_k:
  - 0.0
  - -0.004
  base_exposure_s: 0.003
- id: usi2
  kind: usi
  position_enu_m:
  - 980.0
  - 210.0
  - -6.0
  image_size:
  - 320
  - 320
  projection: equisolid
  center_xy_px:
  - 160.8
  - 158.7
  rotation_deg: -3.5
  tilt_deg: 0.9
  tilt_azimuth_deg: 310.0
  decentering_p:
  - 0.0005
  - 0.0
  base_exposure_s: 0.003
- id: tsi1
  kind: tsi
  position_enu_m:
  - 350.0
  - -420.0
  - 2.0
  image_size:
  - 320
  - 240
  projection: equidistant
  base_exposure_s: 0.001
layers:
- id: cumulus
  base_height_m: 1400
  cover_fraction: 0.12
  optical_depth: 12
  texture_scale_m: 4000
  velocity_ms:
  - 6.0
  - 3.0
  evolution_timescale_s: 1200
  grid_spacing_m: 25
  grid_size: 1024
  seed: 111
- id: cirrus
  base_height_m: 8000
  cover_fraction: 0.65
  optical_depth: 0.9
  optical_depth_spread: 0.5
  edge_width: 0.5
  texture_scale_m: 20000
  velocity_ms:
  - 16.0
  - 5.0
  evolution_timescale_s: 3600
  grid_spacing_m: 80
  grid_size: 512
  seed: 112
aerosol:
  linke_turbidity: 3.0
  haze: 0.15
  stray_light: 0.12
stations:
- id: p01
  position_enu_m:
  - 0.0
  - 0.0
  - 0.0
- id: p02
  position_enu_m:
  - 600.0
  - 300.0
  - -3.0
- id: p03
  position_enu_m:
  - 1200.0
  - 50.0
  - -8.0
- id: p04
  position_enu_m:
  - -500.0
  - 700.0
  - 4.0
- id: p05
  position_enu_m:
  - -900.0
  - -600.0
  - 6.0
- id: p06
  position_enu_m:
  - 400.0
  - -1100.0
  - -2.0
plants:
- id: plant1
  vertices_enu_m:
  - - 700
    - -900
  - - 1200
    - -900
  - - 1200
    - -550
  - - 700
    - -550
  capacity_w: 2.0e6
  tilt_deg: 20
  azimuth_deg: 180
ceilometers:
- id: ceil1
  position_enu_m:
  - 0.0
  - 0.0
  - 0.0
