"""Cloud height methods of the ``height`` stage (seed chapter 5) behind one registry.

Contract of every method registered in :data:`METHODS` (``get_method(name)``)::

    result = method(image1, image2, camera1, camera2, *, cloud1=None, cloud2=None,
                    height_range_m=(250.0, 10000.0), max_zenith_deg=70.0, **options)

- ``image1``, ``image2``: simultaneous fisheye images, ndarray (H, W, 3) RGB radiance or
  codes (or (H, W) grey), float with NaN for missing pixels, each of the size its camera model
  states (``model.image_size == (W, H)``).
- ``camera1``, ``camera2``: :class:`skycast.height.pair.StereoCamera`: the calibrated camera
  model (seed chapter 3) and the position [m] in an east-north-up frame whose origin is the
  reference camera (camera 1 in the CLI and flows).
- ``cloud1``, ``cloud2``: the pixels to match (the seed matches cloud pixels only, section
  5.3.6): a uint8 class raster (0 clear, 1 thin, 2 thick, 255 not sky; 1 and 2 are matched,
  255 is unusable) or a boolean mask; None matches every sky pixel.
- ``height_range_m``: (low, high) physical search range of cloud heights [m] on the frame's
  vertical datum (above the reference camera); it bounds the disparity search.
- ``max_zenith_deg``: the largest zenith angle used in either camera [deg].
- Returns :class:`skycast.height.pair.HeightResult`: the triangulated points
  ``points_enu_m`` (n, 3) [m], their height map, ``seconds`` (wall time of the method:
  pseudo-images, matching and triangulation), the layers (one, or two when the heights form
  two separate groups) and ``summary()``: ``height_p20_m``, ``height_p50_m``, ``height_p80_m``
  (percentiles over all valid points, both layers together, table 5.1), ``n_points``,
  ``method``, ``seconds``, ``layers``.

Registered methods:

- ``dp``: the seed's dense stereo: pseudo-images, column rectification, 41 x 41 NCC,
  scanline dynamic programming, segment filter, optimal triangulation
  (:func:`skycast.height.dense.height_dp`);
- ``sgbm``: OpenCV StereoSGBM on the same rectified pair (:func:`skycast.height.sgbm.height_sgbm`);
- ``gpm``: the whole-image height search of Nguyen and Kleissl (section 5.1.1), one height per
  image (:func:`skycast.height.gpm.height_gpm`).

Method-specific options (``window``, ``min_score``, ``block_size``, ``step_m`` ...) are
documented with each function; a method refuses options it does not take (TypeError).

References
----------
Urquhart, B. (2014), chapter 5.
Nguyen, D. A., Kleissl, J. (2014). Solar Energy 107, 495-509. doi:10.1016/j.solener.2014.05.005
Hirschmueller, H. (2008). IEEE TPAMI 30(2), 328-341. doi:10.1109/TPAMI.2007.1166
"""

from __future__ import annotations

from collections.abc import Callable

from skycast.height.dense import height_dp
from skycast.height.gpm import height_gpm
from skycast.height.pair import HeightResult
from skycast.height.sgbm import height_sgbm
from skycast.registry import Registry

__all__ = ["METHODS", "get_method", "HeightMethod"]

HeightMethod = Callable[..., HeightResult]

METHODS: Registry[HeightMethod] = Registry("height", "cloud height method")
METHODS.add("dp", height_dp, doc="Dense stereo by scanline dynamic programming (seed 5.3)")
METHODS.add("sgbm", height_sgbm, doc="OpenCV StereoSGBM on the rectified pseudo-images")
METHODS.add("gpm", height_gpm, doc="Whole-image height search of Nguyen and Kleissl (seed 5.1.1)")


def get_method(name: str) -> HeightMethod:
    """The height method registered under ``name`` (an unknown name lists the valid ones)."""
    return METHODS.get(name)
