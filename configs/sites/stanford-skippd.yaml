# Stanford University: the SKIPP'D fisheye sky camera whose sun track is in
# shared/data/sun-tracks (yuhao-nie/Cloud-dection-in-sky-images, MIT). The camera clock
# (csl_times.npy) is local time, read as America/Los_Angeles.
id: stanford-skippd
name: Stanford SKIPP'D sky camera
latitude: 37.424107
longitude: -122.174199
altitude_m: 30
camera_timezone: America/Los_Angeles
