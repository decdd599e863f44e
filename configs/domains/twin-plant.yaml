# Forecast domain of the instrument-comparison twin (configs/twin/compare-usi-tsi.yaml): the
# 1 km x 1 km plant around the two cameras as a polygon target of 2.5 m cells (160,000 grid
# points, like the seed's 190,000 at Copper Mountain, section 7.3.3) and the six pyranometers
# inside it as point targets.
id: twin-plant
site: twin-plant
kind: targets
origin_enu_m: [-2000.0, -2000.0]
spacing_m: 2.5
shape: [1600, 1600]
targets:
  - id: plant
    vertices_enu_m: [[-500, -500], [500, -500], [500, 500], [-500, 500]]
    capacity_w: 4.8e7
    tilt_deg: 25
    azimuth_deg: 180
points:
  - {id: p01, position_enu_m: [-400.0, -400.0, 0.0]}
  - {id: p02, position_enu_m: [400.0, -400.0, 0.0]}
  - {id: p03, position_enu_m: [0.0, 0.0, 0.0]}
  - {id: p04, position_enu_m: [-400.0, 400.0, 0.0]}
  - {id: p05, position_enu_m: [400.0, 400.0, 0.0]}
  - {id: p06, position_enu_m: [150.0, -250.0, 0.0]}
