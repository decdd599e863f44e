# Nanyang Technological University, Singapore: site of the WAHRSIS imagers (Savoy et al.).
# Reference imager wahrsis3 (geometry.yaml in shared/data/wahrsis-stereo).
id: wahrsis-ntu
name: NTU Singapore (WAHRSIS)
latitude: 1.343056
longitude: 103.680528
altitude_m: 59
camera_timezone: Asia/Singapore
