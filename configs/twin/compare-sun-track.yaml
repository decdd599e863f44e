# Clear-sky day for the sun-based calibration of the comparison site's USI (seed section 3.5:
# the camera model is fitted to the sun's image positions over most of a day's arc; the
# comparison days' 09:30-12:30 PST window spans too little of the sky for a first fit). Same site
# and cameras as compare-usi-tsi.yaml; no clouds; one image every 10 min while the sun is above
# 10 deg elevation. Render the day before the comparison days into the same archive:
#   skycast twin generate configs/twin/compare-sun-track.yaml --start 2014-11-02 --days 1 \
#       --out archive/compare.zarr
# then: skycast calibrate --site twin-plant --instrument usi --archive archive/compare.zarr \
#       --start 2014-11-02 --end 2014-11-02
# (the TSI is not calibrated: its shadowband hides the sun; it uses its nominal geometry)
id: compare-sun-track
description: clear day for sun-based calibration of the comparison scene's USI (same site and
  cameras as compare-usi-tsi.yaml)
site:
  id: twin-plant
  name: PV plant (synthetic twin)
  latitude: 32.8801
  longitude: -117.2340
  altitude: 120
cadence_s: 600
start_hour_utc: 0.0
hours: 24.0
min_sun_elevation_deg: 10
seed: 20141102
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
layers: []
aerosol:
  linke_turbidity: 3.0
  haze: 0.15
  stray_light: 0.12
