# The demo twin's two USI-like cameras (configs/twin/demo.yaml), about 1 km apart: images,
# calibrations fitted by `skycast calibrate` and the detected cloud classes (`skycast detect`,
# cloud_class/<camera>) as cloud masks, all in the demo archive (pass it with --archive),
# instrument configs as stored with the image cubes. Nothing here reads the twin's truth.
# Heights come out above usi1 (the site origin).
id: twin-demo
description: twin USI cameras usi1 and usi2 of the demo scene
site: twin-ucsd  # the site config the twin stores in the archive
time_tolerance_s: 1
height_range_m: [250, 10000]
max_zenith_deg: 70
method: dp
cloud_mask: {source: product, name: "cloud_class/{camera}"}
cameras:
  - id: usi1
    position_enu_m: [0.0, 0.0, 0.0]
    calibration: {source: archive}
  - id: usi2
    position_enu_m: [980.0, 210.0, -6.0]
    calibration: {source: archive}
