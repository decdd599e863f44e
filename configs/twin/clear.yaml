# Twin scene 'clear'. Clear sky: no cloud layer (clear-sky library, calibration, persistence checks).
id: clear
description: clear sky
site:
  id: twin-ucsd
  name: UC San Diego (synthetic twin)
  latitude: 32.8801
  longitude: -117.2340
  altitude_m: 120
cadence_s: 30
start_hour_utc: 18.0      # 10:00 PST
hours: 3.0
min_sun_elevation_deg: 10
seed: 20140101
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
  - id: tsi1
    kind: tsi
    position_enu_m: [350.0, -420.0, 2.0]
    image_size: [320, 240]
    projection: equidistant
    base_exposure_s: 0.001
layers: []
aerosol:
  linke_turbidity: 3.0
  haze: 0.15
  stray_light: 0.12
stations:
  - {id: g00, position_enu_m: [-1000, -1000, 0.0]}
  - {id: g01, position_enu_m: [-1000, -667, 0.0]}
  - {id: g02, position_enu_m: [-1000, -333, 0.0]}
  - {id: g03, position_enu_m: [-1000, 0, 0.0]}
  - {id: g04, position_enu_m: [-1000, 333, 0.0]}
  - {id: g05, position_enu_m: [-1000, 667, 0.0]}
  - {id: g06, position_enu_m: [-1000, 1000, 0.0]}
  - {id: g10, position_enu_m: [-667, -1000, 0.0]}
  - {id: g11, position_enu_m: [-667, -667, 0.0]}
  - {id: g12, position_enu_m: [-667, -333, 0.0]}
  - {id: g13, position_enu_m: [-667, 0, 0.0]}
  - {id: g14, position_enu_m: [-667, 333, 0.0]}
  - {id: g15, position_enu_m: [-667, 667, 0.0]}
  - {id: g16, position_enu_m: [-667, 1000, 0.0]}
  - {id: g20, position_enu_m: [-333, -1000, 0.0]}
  - {id: g21, position_enu_m: [-333, -667, 0.0]}
  - {id: g22, position_enu_m: [-333, -333, 0.0]}
  - {id: g23, position_enu_m: [-333, 0, 0.0]}
  - {id: g24, position_enu_m: [-333, 333, 0.0]}
  - {id: g25, position_enu_m: [-333, 667, 0.0]}
  - {id: g26, position_enu_m: [-333, 1000, 0.0]}
  - {id: g30, position_enu_m: [0, -1000, 0.0]}
  - {id: g31, position_enu_m: [0, -667, 0.0]}
  - {id: g32, position_enu_m: [0, -333, 0.0]}
  - {id: g33, position_enu_m: [0, 0, 0.0]}
  - {id: g34, position_enu_m: [0, 333, 0.0]}
  - {id: g35, position_enu_m: [0, 667, 0.0]}
  - {id: g36, position_enu_m: [0, 1000, 0.0]}
  - {id: g40, position_enu_m: [333, -1000, 0.0]}
  - {id: g41, position_enu_m: [333, -667, 0.0]}
  - {id: g42, position_enu_m: [333, -333, 0.0]}
  - {id: g43, position_enu_m: [333, 0, 0.0]}
  - {id: g44, position_enu_m: [333, 333, 0.0]}
  - {id: g45, position_enu_m: [333, 667, 0.0]}
  - {id: g46, position_enu_m: [333, 1000, 0.0]}
  - {id: g50, position_enu_m: [667, -1000, 0.0]}
  - {id: g51, position_enu_m: [667, -667, 0.0]}
  - {id: g52, position_enu_m: [667, -333, 0.0]}
  - {id: g53, position_enu_m: [667, 0, 0.0]}
  - {id: g54, position_enu_m: [667, 333, 0.0]}
  - {id: g55, position_enu_m: [667, 667, 0.0]}
  - {id: g56, position_enu_m: [667, 1000, 0.0]}
  - {id: g60, position_enu_m: [1000, -1000, 0.0]}
  - {id: g61, position_enu_m: [1000, -667, 0.0]}
  - {id: g62, position_enu_m: [1000, -333, 0.0]}
  - {id: g63, position_enu_m: [1000, 0, 0.0]}
  - {id: g64, position_enu_m: [1000, 333, 0.0]}
  - {id: g65, position_enu_m: [1000, 667, 0.0]}
  - {id: g66, position_enu_m: [1000, 1000, 0.0]}
