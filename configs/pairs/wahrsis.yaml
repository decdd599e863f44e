# The WAHRSIS stereo pair at NTU Singapore (two whole-sky imagers about 101 m apart), with the
# poses published with the images (Savoy et al. 2017, ../shared/data/wahrsis-stereo/geometry.yaml).
# Image paths are relative to the data root (--data DIR, default ../shared/data).
id: wahrsis
description: WAHRSIS 3 and 4, NTU Singapore; published circle calibration and rotations
site: sites/wahrsis-ntu.yaml
time_tolerance_s: 2
height_range_m: [150, 6000]
max_zenith_deg: 70
method: dp
# no cloud detection stage yet: a red-blue ratio threshold on the HDR radiance stands in
cloud_mask: {source: rbr, threshold: 0.8}
cameras:
  - id: wahrsis3
    instrument: instruments/wahrsis3.yaml
    position_enu_m: [0.0, 0.0, 0.0]
    calibration:
      source: circle
      rotation_convention: savoy-ned
      rotation_matrix: [[0.99555536, 0.09404159, 0.00506982], [-0.09393761, 0.99541774, -0.01786745], [-0.00672686, 0.01731178, 0.99982751]]
    images: {files: wahrsis-stereo/wahrsis3, reduce: 2}
  - id: wahrsis4
    instrument: instruments/wahrsis4.yaml
    position_enu_m: [-2.334, 101.3731, -8.04]
    calibration:
      source: circle
      rotation_convention: savoy-ned
      rotation_matrix: [[0.9710936, -0.23401871, 0.04703662], [0.234924, 0.97190314, -0.01466276], [-0.04228367, 0.02528894, 0.99878553]]
    images: {files: wahrsis-stereo/wahrsis4, reduce: 2}
