# Twin scene 'compare-usi-tsi-reduced': configs/twin/compare-usi-tsi.yaml with one image a minute
# instead of every 30 s and the first two hours of its window (17:30-19:30 UTC, 09:30-11:30 PST)
# instead of three; everything else identical (site, cameras, cloud layer, seeds, sensors), so
# its images are a subset of the full scene's times. The blind instrument comparison documented
# in docs/FORECAST.md ("Blind comparison") was run on this reduced scene because the machine it
# ran on had two cores shared by several jobs; the experiments run on either scene.
# Twin scene 'compare-usi-tsi': the instrument comparison of seed chapter 7 on known truth.
# An HDR fisheye (USI-like) and a TSI-like camera with shadowband stand side by side inside a
# 1 km x 1 km PV plant (the TSI at Copper Mountain Solar 1 was collocated with the plant, seed
# section 7.3.1), watching the same broken cumulus every day from 09:30 to 12:30 PST in
# November (the seed's study months), sun 50-60 deg from the zenith toward the south. The
# shadowband strip runs along the sun's azimuth through the zenith: it hides the sky between
# the plant and the sun, where the clouds shading the plant now are (section 7.4.1), while the
# clouds that shade it minutes later come from upwind (west-south-west), outside the band.
# Render once at small image sizes (skycast twin generate ... --days 7).
id: compare-usi-tsi-reduced
description: USI-like HDR fisheye and TSI-like camera side by side in a PV plant, broken cumulus (one image a minute, two hours a day)
site:
  id: twin-plant
  name: PV plant (synthetic twin)
  latitude: 32.8801
  longitude: -117.2340
  altitude: 120
cadence_s: 60
start_hour_utc: 17.5      # 09:30 PST
hours: 2.0
min_sun_elevation_deg: 15
seed: 20111109
cameras:
  - id: usi
    kind: usi
    position_enu_m: [0.0, 0.0, 0.0]
    image_size: [192, 192]
    projection: equisolid
    rotation_deg: 2.0
    tilt_deg: 0.6
    tilt_azimuth_deg: 140.0
    radial_k: [0.0, -0.004]
    base_exposure_s: 0.003
  - id: tsi
    kind: tsi
    position_enu_m: [40.0, -30.0, 0.0]
    image_size: [192, 144]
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
