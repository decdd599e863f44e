# WAHRSIS 3: Canon EOS 700D with equisolid fisheye, 8-bit JPEG brackets (f/22, ISO 100).
id: wahrsis3
site: wahrsis-ntu
kind: generic
image_size: [5184, 3456]
projection: equisolid
bit_depth: 8
exposure_times_s: [0.0005, 0.002, 0.008]
exposure_regex: '-(?P<exp>low|med|high)\.jpe?g$'
exposure_labels: [low, med, high]
filename_time_regex: '(?P<ts>\d{4}-\d{2}-\d{2}-\d{2}-\d{2}-\d{2})'
filename_time_format: '%Y-%m-%d-%H-%M-%S'
circle_center_xy_px: [2592, 1724]  # (x, y) = (column, row)
circle_radius_px: 1470
position_enu_m: [0.0, 0.0, 0.0]
