# WAHRSIS 4: Canon EOS 750D with equisolid fisheye, 8-bit JPEG brackets (f/22, ISO 100),
# about 101 m north of wahrsis3.
id: wahrsis4
site: wahrsis-ntu
kind: generic
image_size: [6000, 4000]
projection: equisolid
bit_depth: 8
exposure_times_s: [0.0008, 0.003125, 0.0125]
exposure_regex: '-(?P<exp>low|med|high)\.jpe?g$'
exposure_labels: [low, med, high]
filename_time_regex: '(?P<ts>\d{4}-\d{2}-\d{2}-\d{2}-\d{2}-\d{2})'
filename_time_format: '%Y-%m-%d-%H-%M-%S'
circle_center_xy_px: [2975, 2000]  # (x, y) = (column, row)
circle_radius_px: 1665
position_enu_m: [-2.334, 101.3731, -8.04]
