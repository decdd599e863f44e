"""Camera characterisation (seed section 2.5): the science of ``skycast characterise``.

Each module does one job on numpy arrays (no I/O):

- :mod:`.stack`: streaming per-pixel statistics of a series, one integration time at a time;
- :mod:`.dark`: bias, dark current, hot pixels, read noise, the dark reference a_ij(t) (2.5.2);
- :mod:`.prnu`: the 5th-order surface, PRNU, the flat reference (2.5.3);
- :mod:`.linearity`: the exposure-pair response fit and the linear window (2.5.4, fig. 2.8);
- :mod:`.ptc`: the photon transfer curve: gain, read noise, full well, dynamic range (2.5.1);
- :mod:`.flats`: one streaming pass over a flat series feeding the three above;
- :mod:`.hdr_noise`: noise of HDR composites against the shot-noise limit (2.5.6, fig. 2.11);
- :mod:`.stray_light`: shaded/unshaded pairs: fractional intensity and RBR shift (2.5.7);
- :mod:`.colour`: the colour-correction matrix from a chart (2.5.8);
- :mod:`.figures` and :mod:`.report`: matplotlib figures (object-oriented API) and the report
  section / standalone HTML;
- :mod:`.interface`: the flat-reference method registry.
"""
