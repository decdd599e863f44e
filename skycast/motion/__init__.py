"""Cloud motion (seed section 4.3) and advection of cloud maps (section 6.2).

- :mod:`skycast.motion.cloudmap`: pseudo-Cartesian cloud maps at a layer height (eq. 6.1),
  shared with the forecast;
- :mod:`skycast.motion.ncc`: the seed's tile cross-correlation; :mod:`skycast.motion.qc`: level
  1 and level 2 quality control (table 4.1); :mod:`skycast.motion.filter`: the low-pass filter
  of eq. 4.2;
- :mod:`skycast.motion.flow`: dense optical flow (OpenCV DIS, Farneback, pySTEPS);
- :mod:`skycast.motion.layers`: two layers moving differently;
- :mod:`skycast.motion.regional`: a forward-backward checked, layered velocity field with a
  per-cell confidence; :mod:`skycast.motion.blend`: the confidence-weighted blend of advection
  and persistence and its causal weight per horizon;
- :mod:`skycast.motion.synthetic`: evolving synthetic skies with known truth (checks, bench);
- :mod:`skycast.motion.advect`: semi-Lagrangian advection to any horizon;
- :mod:`skycast.motion.interface`: the method registry (``get_method``) and its contract;
- :mod:`skycast.motion.folder`: the folder-mode check on uncalibrated image sequences.
"""
