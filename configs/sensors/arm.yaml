# ARM Southern Great Plains SIRS radiometers (GHI/DNI/DHI, 1 min). Positions come from the
# netCDF files themselves (lat/lon/alt); listed here for reference.
id: arm-sgp
site: arm-sgp
stations:
  - {id: sgpE13, variable: ghi, units: W m-2, latitude: 36.605, longitude: -97.485, altitude_m: 318}
  - {id: sgpC1, variable: ghi, units: W m-2, latitude: 36.605, longitude: -97.485, altitude_m: 318}
