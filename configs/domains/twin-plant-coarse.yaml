# Forecast domain of the months-long comparison (configs/twin/compare-usi-tsi-months.yaml,
# bench/months.py): configs/domains/twin-plant.yaml on 20 m cells instead of 2.5 m (200 x 200
# grid points over the same 4 km x 4 km; the plant polygon 2,500 cells instead of 160,000), for
# machine time. The plant and the six pyranometers are those of twin-plant.
id: twin-plant-coarse
site: twin-plant
kind: targets
origin_enu_m: [-2000.0, -2000.0]
spacing_m: 20.0
shape: [200, 200]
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
