"""Method registry of the characterisation stage: how the flat reference is made.

``METHODS`` holds the flat-reference methods (seed section 2.5.3). Call contract of every
entry::

    flat = method(mean_signal, *, pattern=None, ad_halves=False, order=5, mask=None)

``mean_signal`` is the (H, W) frame-averaged, dark-corrected signal of a flat or smooth source
[counts]; ``pattern`` the Bayer pattern (one normalisation per colour channel) or None; the
result is the (H, W) float32 relative gain [1] with mean 1 per channel, the map
:func:`skycast.imaging.radiometry.flat_correct` divides by.

- ``uniform``: the direct approach (a uniformly lit flat field, vignetting and A/D halves kept);
- ``surface``: a smooth source divided by its 5th-order surface (small-scale gains only).
"""

from __future__ import annotations

from skycast.characterise.prnu import flat_surface, flat_uniform
from skycast.registry import Registry

__all__ = ["METHODS", "get_method"]

METHODS: Registry = Registry("flat-reference", "flat-reference method")
METHODS.add("uniform", flat_uniform)
METHODS.add("surface", flat_surface)


def get_method(name: str):
    """The flat-reference method registered under ``name`` (``uniform`` or ``surface``)."""
    return METHODS.get(name)
