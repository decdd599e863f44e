# NOAA SURFRAD Alamosa, Colorado (file surfrad-slv16001.dat, pvlib-python test data).
# Position from the file header (longitude there is degrees west without a sign).
id: surfrad-slv
site: surfrad-slv
stations:
  - {id: alamosa, variable: ghi, units: W m-2, latitude: 37.70, longitude: -105.92, altitude_m: 2317}
