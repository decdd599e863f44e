# Twin scene 'forecast-broken': a held-out day for the folder forecast (docs/FORECAST.md).
# Broken, fast-evolving cumulus (cover 0.5, evolution time scale 10 min) under a thin
# veil, one USI-like camera at 60 s (the cadence of a real 1-min JPEG camera) and one
# pyranometer at the camera, two and a half hours (160-px images: small enough to render on a
# loaded 2-core machine). Not used to tune anything: the folder forecast's
# choices were made on the demo day; this scene only scores them.
id: forecast-broken
description: broken fast-evolving cumulus over one camera and one pyranometer (folder forecast check)
site:
  id: twin-ucsd
  name: UC San Diego (synthetic twin)
  latitude: 32.8801
  longitude: -117.2340
  altitude_m: 120
cadence_s: 60
start_hour_utc: 17.0      # 09:00 PST
hours: 2.5
min_sun_elevation_deg: 10
seed: 20141103
cameras:
  - id: usi1
    kind: usi
    position_enu_m: [0.0, 0.0, 0.0]
    image_size: [160, 160]
    projection: equisolid
    rotation_deg: 2.0
    tilt_deg: 0.6
    tilt_azimuth_deg: 140.0
    radial_k: [0.0, -0.004]
    base_exposure_s: 0.003
layers:
  - id: cumulus
    base_height_m: 1200
    cover_fraction: 0.5
    optical_depth: 18
    texture_scale_m: 6000
    inner_scale_m: 500
    small_scale_fraction: 0.25
    velocity_ms: [4.0, -5.0]
    evolution_timescale_s: 600
    grid_spacing_m: 25
    grid_size: 1024
    seed: 11
  - id: cirrus
    base_height_m: 7500
    cover_fraction: 0.3
    optical_depth: 0.8
    edge_width: 0.6
    texture_scale_m: 20000
    velocity_ms: [12.0, 2.0]
    evolution_timescale_s: 3600
    grid_spacing_m: 80
    grid_size: 512
    seed: 12
aerosol:
  linke_turbidity: 3.2
  haze: 0.15
  stray_light: 0.12
stations:
  - {id: p01, position_enu_m: [0.0, 0.0, 0.0]}
