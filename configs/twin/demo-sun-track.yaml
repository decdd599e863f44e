# Clear-sky day for the sun-based calibration of the demo cameras (seed section 3.5: the camera
# model is fitted to the sun's image positions over most of a day's arc; a 90-minute window spans
# too little of the sky). Same site and cameras as demo.yaml; no clouds; one image every 10 min
# while the sun is above 10 deg elevation.
id: demo-sun-track
description: clear day for sun-based calibration of the demo scene's cameras (same
  site and cameras as demo.yaml)
site:
  id: twin-ucsd
  name: UC San Diego (synthetic twin)
  latitude: 32.8801
  longitude: -117.234
  altitude_m: 120
cadence_s: 600
start_hour_utc: 0.0
hours: 24.0
min_sun_elevation_deg: 10
seed: 20140101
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
layers: []
aerosol:
  linke_turbidity: 3.0
  haze: 0.15
  stray_light: 0.12
