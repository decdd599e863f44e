# University of Oregon SRML, Eugene station (EU), file SRML-day-EUPO1801.txt (pvlib test data).
# Approximate position of the Eugene station (UO SRML station list); the file itself has none.
id: srml-eugene
site: srml-eugene
stations:
  - {id: EUPO, variable: ghi, units: W m-2, latitude: 44.0467, longitude: -123.0743, altitude_m: 150}
