# Forecast domain of the demo twin site (configs/twin/demo.yaml): the seed's 1,600 x 1,600 grid
# of 2.5 m cells (section 6.5.1) around the reference camera usi1, the 2 MW plant's panel
# footprint as a polygon target and the six pyranometers as point targets (ids as in the
# twin's sensor network, so their measurements are the targets' own).
id: twin-ucsd-demo
site: twin-ucsd
kind: grid
origin_enu_m: [-2000.0, -2000.0]
spacing_m: 2.5
shape: [1600, 1600]
altitude_m: 0.0
targets:
  - id: plant1
    vertices_enu_m: [[700, -900], [1200, -900], [1200, -550], [700, -550]]
    altitude_m: 0.0
    capacity_w: 2.0e6
    tilt_deg: 20
    azimuth_deg: 180
points:
  - {id: p01, position_enu_m: [0.0, 0.0, 0.0]}
  - {id: p02, position_enu_m: [600.0, 300.0, -3.0]}
  - {id: p03, position_enu_m: [1200.0, 50.0, -8.0]}
  - {id: p04, position_enu_m: [-500.0, 700.0, 4.0]}
  - {id: p05, position_enu_m: [-900.0, -600.0, 6.0]}
  - {id: p06, position_enu_m: [400.0, -1100.0, -2.0]}
