# Twin scene 'compare-usi-tsi-months': configs/twin/compare-usi-tsi-reduced.yaml cut down for a
# months-long comparison on a Dask cluster (bench/months.py, docs/NIGHTLY.md "Months on a
# cluster") on a small machine: one image every 2 min instead of every minute, 40 minutes a
# day (17:30-18:10 UTC, 09:30-10:10 PST: 21 times a day) instead of two hours, and images of
# 64 x 64 (USI) and 64 x 48 (TSI) px instead of 192 x 192 and 192 x 144. Site, camera
# geometry, cloud layer, seeds, stations, plant and ceilometer are those of the reduced scene,
# so every day sees the same broken cumulus at 1,600 m advected on (the cloud field is a
# function of time).
id: compare-usi-tsi-months
description: USI-like HDR fisheye and TSI-like camera in a PV plant, broken cumulus (64 px, one image every 2 min, 40 min a day)
site:
  id: twin-plant
  name: PV plant (synthetic twin)
  latitude: 32.8801
  longitude: -117.2340
  altitude: 120
cadence_s: 120
start_hour_utc: 17.5      # 09:30 PST
hours: 0.6667
min_sun_elevation_deg: 15
seed: 20111109
cameras:
  - id: usi
    kind: usi
    position_enu_m: [0.0, 0.0, 0.0]
    image_size: [64, 64]
    projection: equisolid
    rotation_deg: 2.0
    tilt_deg: 0.6
    tilt_azimuth_deg: 140.0
    radial_k: [0.0, -0.004]
    base_exposure_s: 0.003
  - id: tsi
    kind: tsi
    position_enu_m: [40.0, -30.0, 0.0]
    image_size: [64, 48]
    projection: equidistant
    base_exposure_s: 0.001
layers:
  - id: cumulus
    base_height_m: 1600
    cover_fraction: 0.4
    optical_depth: 14
    texture_scale_m: 8000
    inner_scale_m: 600
    small_scale_fraction: 0.2
    velocity_ms: [7.0, 2.5]
    evolution_timescale_s: 1800
    grid_spacing_m: 25
    grid_size: 1024
    seed: 11
aerosol:
  linke_turbidity: 3.0
  haze: 0.15
  stray_light: 0.12
stations:
  - {id: p01, position_enu_m: [-400.0, -400.0, 0.0]}
  - {id: p02, position_enu_m: [400.0, -400.0, 0.0]}
  - {id: p03, position_enu_m: [0.0, 0.0, 0.0]}
  - {id: p04, position_enu_m: [-400.0, 400.0, 0.0]}
  - {id: p05, position_enu_m: [400.0, 400.0, 0.0]}
  - {id: p06, position_enu_m: [150.0, -250.0, 0.0]}
plants:
  - id: plant
    vertices_enu_m: [[-500, -500], [500, -500], [500, 500], [-500, 500]]
    capacity_w: 4.8e7
    tilt_deg: 25
    azimuth_deg: 180
    sample_spacing_m: 50
ceilometers:
  - {id: ceil, position_enu_m: [0.0, 0.0, 0.0]}
