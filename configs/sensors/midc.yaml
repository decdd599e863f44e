# NREL MIDC daily files (pvlib test data). The station of these sample files is not named in
# them, so no position is given; clocks are local standard time (header column MST/CST).
id: midc
site: midc
stations:
  - {id: midc, variable: ghi, units: W m-2}
