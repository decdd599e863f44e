# Single textured cumulus layer seen by one USI-like camera: the truth for the cloud-motion checks
# (single layer of known velocity). 40 minutes at 30 s; same site and camera as demo.yaml's usi1.
id: motion-cumulus
description: one broken cumulus layer of known velocity over one USI-like camera (cloud motion truth)
site:
  id: twin-ucsd
  name: UC San Diego (synthetic twin)
  latitude: 32.8801
  longitude: -117.2340
  altitude_m: 120
cadence_s: 30
start_hour_utc: 18.0
hours: 0.6667
min_sun_elevation_deg: 10
seed: 20140102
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
    cover_fraction: 0.4
    optical_depth: 14
    texture_scale_m: 4000
    velocity_ms: [7.0, -4.0]
    evolution_timescale_s: 1800
    grid_spacing_m: 25
    grid_size: 1024
    seed: 11
aerosol:
  linke_turbidity: 3.0
  haze: 0.15
  stray_light: 0.12
ceilometers:
  - {id: ceil1, position_enu_m: [0.0, 0.0, 0.0]}
