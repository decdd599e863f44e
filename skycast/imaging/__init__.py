"""Image ingestion science (seed chapter 2): raw-frame radiometry, HDR, demosaicing, colour,
camera response recovery for 8-bit brackets, tone-mapped previews and 16-bit encoding.

Modules: :mod:`~skycast.imaging.radiometry` (dark and flat, eqs. 2.2-2.4),
:mod:`~skycast.imaging.hdr` (linear composite, sec. 2.5.5), :mod:`~skycast.imaging.demosaic`,
:mod:`~skycast.imaging.color` (sec. 2.5.8), :mod:`~skycast.imaging.response` (Debevec-Malik),
:mod:`~skycast.imaging.tonemap`, :mod:`~skycast.imaging.encode`, :mod:`~skycast.imaging.pipeline`.
"""
