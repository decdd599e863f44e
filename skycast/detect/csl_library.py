"""The clear-sky library (CSL) of an instrument and the clear periods it is built from (seed
sections 4.2.2 and 4.2.4; detection with it is :mod:`skycast.detect.csl`).

**Library** (section 4.2.2, fig. 4.4; three-dimensional as in 4.2.4, fig. 4.7): the mean and
standard deviation of the clear-sky red-blue ratio (RBR) as a function of pixel zenith angle,
scattering (sun-pixel) angle and solar zenith angle, for one instrument. It is accumulated as
sums (count, sum, sum of squares per bin), so libraries of different days merge exactly and a
nightly run can add new clear days to the stored one (:meth:`ClearSkyLibrary.merge`). Bins
without data take the value of the nearest bin with data (first within the same solar zenith,
then from the nearest solar zenith).

**Clear periods** from which it is built: :func:`clear_times_from_sensors` (clear-sky index
near 1 and steady, where a site has pyranometers) or :func:`is_clear_image` (images with
almost no pixel above the fixed RBR cloud threshold outside the circumsolar region, where it
has none).

References
----------
Chow, C. W., Urquhart, B., Lave, M., et al. (2011). Intra-hour forecasting with a total sky
imager at the UC San Diego solar energy testbed. Solar Energy 85, 2881-2893.
doi:10.1016/j.solener.2011.08.025
Ghonima, M. S., Urquhart, B., Chow, C. W., et al. (2012). A method for cloud detection and
opacity classification based on ground based sky imagery. Atmos. Meas. Tech. 5, 2881-2892.
doi:10.5194/amt-5-2881-2012
Urquhart, B. (2014), sections 4.2.2 and 4.2.4, figures 4.4 and 4.7.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import xarray as xr

from skycast.detect.features import rbr as rbr_feature
from skycast.geometry.rays import scattering_angle_deg

__all__ = [
    "ClearSkyLibrary",
    "empty_library",
    "clear_times_from_sensors",
    "clear_images_from_sensors",
    "is_clear_image",
    "LIBRARY_FORMAT",
]

LIBRARY_FORMAT = 1
"""Version of the stored library layout (attribute ``format``)."""

_FAR_DEG = 35.0
"""Pixels farther than this from the sun [deg] give a clear image's RBR / background
percentile (the haze correction's reference)."""


@dataclass
class ClearSkyLibrary:
    """Clear-sky RBR statistics per (solar zenith, pixel zenith, scattering angle) bin.

    Attributes
    ----------
    instrument : str
    encoding : {"linear", "display"}
    zenith_step_deg, scattering_step_deg, sun_zenith_step_deg : float
        Bin widths [deg]; bins start at 0 (zenith 0-90, scattering 0-180, sun zenith 0-90).
    count, rbr_sum, rbr_sumsq : ndarray (n_sun, n_zenith, n_scattering) float64
    q_sum, q_n : float
        Sum and number of the per-image 10th percentiles of RBR / RBR_csl of the clear images
        (their mean is :attr:`q10_clear`).
    version : int
        Incremented by every :meth:`merge`.
    source_days : list of str
        UTC days (``YYYY-MM-DD``) whose clear images are in the library.
    calibration_id : str or None
    """

    instrument: str
    encoding: str
    zenith_step_deg: float
    scattering_step_deg: float
    sun_zenith_step_deg: float
    count: np.ndarray
    rbr_sum: np.ndarray
    rbr_sumsq: np.ndarray
    q_sum: float = 0.0
    q_n: int = 0
    version: int = 0
    source_days: list[str] = field(default_factory=list)
    calibration_id: str | None = None

    # -- statistics -------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.count.shape

    @property
    def n_images(self) -> int:
        return int(self.q_n)

    @property
    def q10_clear(self) -> float:
        """Mean 10th percentile of RBR / RBR_csl over the clear images (1 if unknown)."""
        return float(self.q_sum / self.q_n) if self.q_n else 1.0

    def mean(self) -> np.ndarray:
        """Mean clear-sky RBR per bin, NaN where empty, (n_sun, n_zenith, n_scattering)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.count > 0, self.rbr_sum / self.count, np.nan)

    def std(self) -> np.ndarray:
        """Standard deviation of the clear-sky RBR per bin (fig. 4.4b), NaN where < 2 samples."""
        with np.errstate(invalid="ignore", divide="ignore"):
            m = self.rbr_sum / self.count
            v = self.rbr_sumsq / self.count - m * m
            return np.where(self.count > 1, np.sqrt(np.maximum(v, 0.0)), np.nan)

    def filled_mean(self) -> np.ndarray:
        """:meth:`mean` with empty bins filled from the nearest bin with data (docstring)."""
        m, have, slice_ok = self._mean_have()
        return np.stack([_fill_slice(m, have, slice_ok, i) for i in range(m.shape[0])])

    def _mean_have(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`mean`, its bins with data and its solar-zenith slices with data; ValueError
        for a library without data."""
        m = self.mean()
        have = np.isfinite(m)
        if not have.any():
            raise ValueError(f"clear-sky library of {self.instrument} holds no clear pixels")
        return m, have, have.any(axis=(1, 2))

    def table(self, sun_zenith_deg: float) -> np.ndarray:
        """(n_zenith, n_scattering) float32 background RBR at a solar zenith, linearly
        interpolated between the solar-zenith bin centres of :meth:`filled_mean`."""
        ns = self.shape[0]
        x = float(sun_zenith_deg) / self.sun_zenith_step_deg - 0.5
        i0 = int(np.clip(np.floor(x), 0, ns - 1))
        i1 = min(i0 + 1, ns - 1)
        w = float(np.clip(x - i0, 0.0, 1.0)) if i1 > i0 else 0.0
        return ((1 - w) * self._filled(i0) + w * self._filled(i1)).astype(np.float32)

    def _key(self) -> tuple:
        return (self.version, int(self.count.sum()))

    def _filled(self, i: int) -> np.ndarray:
        """Solar-zenith slice ``i`` of :meth:`filled_mean` (read only), each slice filled once
        while the library is unchanged; a library changed in place by :meth:`add_image` fills
        again only the slice the image went to (a slice is filled from its own bins, or copies
        the nearest slice with data)."""
        cache = self.__dict__.setdefault("_cache", {})
        if cache.get("key") != self._key():
            m, have, slice_ok = self._mean_have()
            cache.clear()
            cache.update(key=self._key(), mean=m, have=have, slice_ok=slice_ok, slices={})
        i = _nearest_slice_with_data(cache["slice_ok"], i)  # an empty slice: that one's copy
        if i not in cache["slices"]:
            cache["slices"][i] = _fill_slice(cache["mean"], cache["have"], cache["slice_ok"], i)
        return cache["slices"][i]

    def _slice_changed(self, sb: int, key_before: tuple) -> None:
        """After slice ``sb``'s sums changed in place: refresh its mean and drop its filled
        slice if the cache was current before (``key_before``), else drop the cache."""
        cache = self.__dict__.get("_cache")
        if not cache or cache.get("key") != key_before:
            self.__dict__.pop("_cache", None)
            return
        with np.errstate(invalid="ignore", divide="ignore"):
            cache["mean"][sb] = np.where(self.count[sb] > 0, self.rbr_sum[sb] / self.count[sb],
                                         np.nan)
        cache["have"][sb] = np.isfinite(cache["mean"][sb])
        cache["slice_ok"][sb] = cache["have"][sb].any()
        cache["slices"].pop(sb, None)
        cache["key"] = self._key()

    def lookup(self, zenith_deg: np.ndarray, scattering_deg: np.ndarray,
               sun_zenith_deg: float) -> np.ndarray:
        """Background RBR of pixels (nearest zenith / scattering bin), same shape, float32."""
        t = self.table(sun_zenith_deg)
        zb = self._zbin(zenith_deg)
        cb = np.clip((np.nan_to_num(scattering_deg) / self.scattering_step_deg).astype(int), 0,
                     t.shape[1] - 1)
        out = t[zb, cb]
        return np.where(np.isfinite(zenith_deg) & np.isfinite(scattering_deg), out,
                        np.nan).astype(np.float32)

    def _zbin(self, zenith_deg: np.ndarray) -> np.ndarray:
        return np.clip((np.nan_to_num(zenith_deg) / self.zenith_step_deg).astype(int), 0,
                       self.shape[1] - 1)

    # -- building ---------------------------------------------------------------------------

    def add_image(self, image: np.ndarray, zenith_deg: np.ndarray, azimuth_deg: np.ndarray,
                  sun_zenith_deg: float, sun_azimuth_deg: float, *,
                  sky: np.ndarray | None = None, day: str | None = None,
                  min_scattering_deg: float = 2.5, view=None,
                  scattering_deg: np.ndarray | None = None,
                  use_numba: bool | None = None) -> ClearSkyLibrary:
        """Accumulate the sky pixels of one clear image (in place); returns ``self``.

        Pixels within ``min_scattering_deg`` of the sun (the disc) are left out. ``view``: the
        camera's :class:`skycast.geometry.rays.ViewVectors` of the same directions, shared by
        its images (the scattering angle without recomputing them). ``scattering_deg``: that
        angle already computed for this image (``view.scattering_deg(sun_zenith_deg,
        sun_azimuth_deg)``, read only), e.g. by a caller that also tested the image for
        clouds with it. ``use_numba``: the sums in one compiled pass
        (:func:`skycast.detect._kernels.csl_accumulate`, default where numba is installed) or
        through ``np.bincount`` (the reference): the same library.
        """
        from skycast.detect._kernels import HAVE_NUMBA

        r = rbr_feature(image, encoding=self.encoding)
        if scattering_deg is not None:
            chi = np.asarray(scattering_deg)
        elif view is None:
            chi = scattering_angle_deg(zenith_deg, azimuth_deg, sun_zenith_deg,
                                       sun_azimuth_deg)
        else:
            chi = view.scattering_deg(sun_zenith_deg, sun_azimuth_deg)
        compiled = HAVE_NUMBA if use_numba is None else (use_numba and HAVE_NUMBA)
        sums = (self._image_sums_compiled if compiled else self._image_sums)(
            r, np.asarray(zenith_deg), chi, sky, min_scattering_deg)
        if sums is None:  # no usable pixel
            return self
        count, rsum, rsumsq, zb_far, cb_far, v_far = sums
        sb = int(np.clip(sun_zenith_deg / self.sun_zenith_step_deg, 0, self.shape[0] - 1))
        key_before = self._key()
        self.count[sb] += count
        self.rbr_sum[sb] += rsum
        self.rbr_sumsq[sb] += rsumsq
        self._slice_changed(sb, key_before)
        # the clear-image percentile of RBR / background, for the haze correction: the
        # background of the pixels far from the sun (:meth:`lookup` at the bins above: the
        # same values, the pixels here all finite)
        if v_far.size > 50:
            bg = self.table(sun_zenith_deg)[zb_far, cb_far]
            self.q_sum += float(np.percentile(v_far / bg, 10))
            self.q_n += 1
        if day is not None and day not in self.source_days:
            self.source_days = sorted([*self.source_days, day])
        return self

    def _image_sums(self, r, zen, chi, sky, min_chi: float):
        """One image's per-bin (count, RBR sum, RBR sum of squares), each (n_zenith,
        n_scattering), and the zenith bin, scattering bin and RBR of its usable pixels far
        from the sun, through ``np.bincount`` (the reference); None without a usable pixel."""
        ok = np.isfinite(r) & np.isfinite(zen) & np.isfinite(chi) & (zen < 90)
        ok &= chi >= min_chi
        if sky is not None:
            ok &= np.asarray(sky, bool)
        if not ok.any():
            return None
        zb = self._zbin(zen[ok])
        cb = np.clip((chi[ok] / self.scattering_step_deg).astype(int), 0, self.shape[2] - 1)
        v = r[ok].astype(np.float64)
        flat = zb * self.shape[2] + cb
        nzc = self.shape[1] * self.shape[2]
        far = chi[ok] > _FAR_DEG
        return (np.bincount(flat, minlength=nzc).reshape(self.shape[1:]),
                np.bincount(flat, v, minlength=nzc).reshape(self.shape[1:]),
                np.bincount(flat, v * v, minlength=nzc).reshape(self.shape[1:]),
                zb[far], cb[far], v[far])

    def _image_sums_compiled(self, r, zen, chi, sky, min_chi: float):
        """:meth:`_image_sums` in one compiled pass (:func:`skycast.detect._kernels.
        csl_accumulate`): the pixels in the same order, so the same sums; the steps divide in
        the arrays' own precision, as numpy does with a Python float."""
        from skycast.detect._kernels import csl_accumulate

        n = r.size
        sk = np.ones(n, bool) if sky is None else np.ascontiguousarray(sky, bool).reshape(-1)
        zen = np.ascontiguousarray(zen).reshape(-1)
        chi = np.ascontiguousarray(chi).reshape(-1)
        nz, nc = self.shape[1], self.shape[2]
        count = np.zeros((nz, nc), np.int64)
        rsum = np.zeros((nz, nc))
        rsumsq = np.zeros((nz, nc))
        zb_far = np.empty(n, np.int64)
        cb_far = np.empty(n, np.int64)
        v_far = np.empty(n)
        n_ok, n_far = csl_accumulate(
            np.ascontiguousarray(r).reshape(-1), zen, chi, sk, chi.dtype.type(min_chi),
            zen.dtype.type(self.zenith_step_deg), chi.dtype.type(self.scattering_step_deg),
            chi.dtype.type(_FAR_DEG), count, rsum, rsumsq, zb_far, cb_far, v_far)
        if n_ok == 0:
            return None
        return count, rsum, rsumsq, zb_far[:n_far], cb_far[:n_far], v_far[:n_far]

    def merge(self, other: ClearSkyLibrary) -> ClearSkyLibrary:
        """A new library with the statistics of both (days of ``other`` already in ``self``
        are not added twice); ``version`` is one more than ``self``'s."""
        if (other.shape != self.shape or other.encoding != self.encoding
                or other.instrument != self.instrument):
            raise ValueError(f"cannot merge libraries of {self.instrument}/{self.encoding} "
                             f"{self.shape} and {other.instrument}/{other.encoding} "
                             f"{other.shape}")
        new_days = [d for d in other.source_days if d not in self.source_days]
        if other.source_days and not new_days:
            return replace(self, version=self.version)
        return replace(
            self, count=self.count + other.count, rbr_sum=self.rbr_sum + other.rbr_sum,
            rbr_sumsq=self.rbr_sumsq + other.rbr_sumsq, q_sum=self.q_sum + other.q_sum,
            q_n=self.q_n + other.q_n, version=self.version + 1,
            source_days=sorted(set(self.source_days) | set(other.source_days)),
            calibration_id=other.calibration_id or self.calibration_id)

    # -- storage ----------------------------------------------------------------------------

    def to_dataset(self) -> xr.Dataset:
        """The library as an xarray Dataset (the archive product ``csl/<instrument>``)."""
        ns, nz, nc = self.shape
        coords = {
            "sun_zenith": ("sun_zenith", (np.arange(ns) + 0.5) * self.sun_zenith_step_deg,
                           {"units": "degree", "long_name": "solar zenith angle (bin centre)"}),
            "zenith": ("zenith", (np.arange(nz) + 0.5) * self.zenith_step_deg,
                       {"units": "degree", "long_name": "pixel zenith angle (bin centre)"}),
            "scattering": ("scattering", (np.arange(nc) + 0.5) * self.scattering_step_deg,
                           {"units": "degree", "long_name": "sun-pixel (scattering) angle"}),
        }
        dims = ("sun_zenith", "zenith", "scattering")
        ds = xr.Dataset({
            "count": (dims, self.count, {"units": "1", "long_name": "clear pixels per bin"}),
            "rbr_sum": (dims, self.rbr_sum, {"units": "1", "long_name": "sum of clear RBR"}),
            "rbr_sumsq": (dims, self.rbr_sumsq, {"units": "1",
                                                 "long_name": "sum of squared clear RBR"}),
            "rbr_mean": (dims, self.mean().astype(np.float32), {
                "units": "1", "long_name": "mean clear-sky red-blue ratio (seed fig. 4.4a)"}),
        }, coords=coords)
        ds.attrs.update({
            "format": LIBRARY_FORMAT, "instrument": self.instrument, "encoding": self.encoding,
            "version": int(self.version), "source_days": list(self.source_days),
            "q_sum": float(self.q_sum), "q_n": int(self.q_n),
            "calibration_id": self.calibration_id or "",
            "zenith_step_deg": self.zenith_step_deg,
            "scattering_step_deg": self.scattering_step_deg,
            "sun_zenith_step_deg": self.sun_zenith_step_deg,
            "long_name": "clear-sky library (seed sections 4.2.2-4.2.4)",
        })
        return ds

    @classmethod
    def from_dataset(cls, ds: xr.Dataset) -> ClearSkyLibrary:
        """Inverse of :meth:`to_dataset`."""
        a = ds.attrs
        if int(a.get("format", 0)) > LIBRARY_FORMAT:
            raise ValueError(f"clear-sky library format {a.get('format')} is newer than this "
                             f"skycast ({LIBRARY_FORMAT})")
        days = a.get("source_days", [])
        return cls(
            instrument=str(a["instrument"]), encoding=str(a["encoding"]),
            zenith_step_deg=float(a["zenith_step_deg"]),
            scattering_step_deg=float(a["scattering_step_deg"]),
            sun_zenith_step_deg=float(a["sun_zenith_step_deg"]),
            count=np.asarray(ds["count"].values, np.float64),
            rbr_sum=np.asarray(ds["rbr_sum"].values, np.float64),
            rbr_sumsq=np.asarray(ds["rbr_sumsq"].values, np.float64),
            q_sum=float(a.get("q_sum", 0.0)), q_n=int(a.get("q_n", 0)),
            version=int(a.get("version", 0)),
            source_days=[str(d) for d in (days if isinstance(days, list | tuple) else [days])],
            calibration_id=a.get("calibration_id") or None)


def _nearest_slice_with_data(slice_ok: np.ndarray, i: int) -> int:
    """``i`` if solar-zenith slice ``i`` holds data, else the nearest slice that does (the
    lower one of two as near)."""
    if slice_ok[i]:
        return int(i)
    ok_i = np.flatnonzero(slice_ok)
    return int(ok_i[np.argmin(np.abs(ok_i - i))])


def _fill_slice(m: np.ndarray, have: np.ndarray, slice_ok: np.ndarray, i: int) -> np.ndarray:
    """Slice ``i`` of the mean ``m`` (n_sun, n_zenith, n_scattering) with its empty bins
    (``~have``) filled from the nearest bin with data (``scipy.ndimage.distance_transform_edt``);
    a slice without data is the nearest slice with data (``slice_ok``), filled."""
    from scipy.ndimage import distance_transform_edt

    i = _nearest_slice_with_data(slice_ok, i)
    if have[i].all():
        return m[i].copy()
    _, idx = distance_transform_edt(~have[i], return_indices=True)
    return m[i][idx[0], idx[1]]


def empty_library(instrument: str, encoding: str = "linear", *, zenith_step_deg: float = 2.0,
                  scattering_step_deg: float = 2.0, sun_zenith_step_deg: float = 5.0,
                  calibration_id: str | None = None) -> ClearSkyLibrary:
    """A library with no data and the given bin widths [deg]."""
    if encoding not in ("linear", "display"):
        raise ValueError(f"encoding {encoding!r}: use 'linear' or 'display'")
    shape = (int(np.ceil(90 / sun_zenith_step_deg)), int(np.ceil(90 / zenith_step_deg)),
             int(np.ceil(180 / scattering_step_deg)))
    z = np.zeros(shape)
    return ClearSkyLibrary(instrument, encoding, zenith_step_deg, scattering_step_deg,
                           sun_zenith_step_deg, z.copy(), z.copy(), z.copy(),
                           calibration_id=calibration_id)


# -- clear periods -----------------------------------------------------------------------------

def clear_times_from_sensors(kt: np.ndarray, *, kt_range: tuple[float, float] = (0.92, 1.12),
                             window: int = 5, max_std: float = 0.02) -> np.ndarray:
    """Clear times from a clear-sky index series: every sample in a centred ``window`` within
    ``kt_range`` and with standard deviation at most ``max_std``. (n,) -> (n,) bool.

    ``kt`` is GHI / GHI_clear at the image times (NaN: unknown, never clear); pass the station
    nearest the camera, or the median over stations.
    """
    k = np.asarray(kt, dtype=float)
    n = k.size
    ok = np.isfinite(k) & (k >= kt_range[0]) & (k <= kt_range[1])
    out = np.zeros(n, bool)
    h = window // 2
    for i in range(n):
        a, b = max(0, i - h), min(n, i + h + 1)
        if ok[a:b].all() and np.std(k[a:b]) <= max_std:
            out[i] = True
    return out


def clear_images_from_sensors(sensor_times_ns, kt, image_times_ns, *,
                              tolerance_s: float = 60.0) -> np.ndarray:
    """Which images are clear by the site's sensors: the clear times of the sensors' clear-sky
    index (:func:`clear_times_from_sensors` on the median over stations) at the sample nearest
    each image time within ``tolerance_s``.

    Parameters
    ----------
    sensor_times_ns : (n,) int64, increasing
    kt : (n,) or (n, stations) clear-sky index [-], NaN missing
    image_times_ns : (m,) int64

    Returns
    -------
    (m,) float: 1 clear, 0 not clear, NaN where no sample with a known index is near.
    """
    import warnings

    k = np.asarray(kt, dtype=float)
    if k.ndim == 2:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # times without any station
            k = np.nanmedian(k, axis=1)
    t = np.asarray(sensor_times_ns, np.int64)
    it = np.asarray(image_times_ns, np.int64)
    out = np.full(it.size, np.nan)
    if t.size == 0:
        return out
    clear = clear_times_from_sensors(k)
    pos = np.clip(np.searchsorted(t, it), 0, t.size - 1)
    prev = np.clip(pos - 1, 0, t.size - 1)
    near = np.where(np.abs(t[pos] - it) <= np.abs(t[prev] - it), pos, prev)
    known = (np.abs(t[near] - it) <= int(tolerance_s * 1e9)) & np.isfinite(k[near])
    out[known] = clear[near[known]].astype(float)
    return out


def is_clear_image(image: np.ndarray, *, sky: np.ndarray | None = None,
                   scattering_deg: np.ndarray | None = None,
                   zenith_deg: np.ndarray | None = None, encoding: str = "linear",
                   max_cloud_fraction: float = 0.01, circumsolar_deg: float = 35.0,
                   max_zenith_deg: float = 70.0) -> bool:
    """Whether an image is clear enough for the library: fewer than ``max_cloud_fraction`` of
    its sky pixels outside the circumsolar region and above the horizon band (zenith below
    ``max_zenith_deg``, where clear sky is whitest) exceed the fixed RBR thick-cloud threshold
    (:data:`skycast.detect.thresholds.DEFAULT_THRESHOLDS`), and the spread of their RBR
    (90th minus 10th percentile) is below 0.15. The thick threshold keeps hazy and grey
    JPEG skies usable; a uniform thin veil can pass as clear, which is why sensor clear-sky
    indices are preferred where a site has them."""
    from skycast.detect.thresholds import DEFAULT_THRESHOLDS

    r = rbr_feature(image, encoding=encoding)
    ok = np.isfinite(r) if sky is None else (np.asarray(sky, bool) & np.isfinite(r))
    with np.errstate(invalid="ignore"):
        if scattering_deg is not None:
            ok &= np.asarray(scattering_deg) > circumsolar_deg
        if zenith_deg is not None:
            ok &= np.asarray(zenith_deg) < max_zenith_deg
    if ok.sum() < 100:
        return False
    thick = DEFAULT_THRESHOLDS["rbr"][encoding][1]
    v = r[ok]
    spread = float(np.percentile(v, 90) - np.percentile(v, 10))
    return float(np.mean(v > thick)) < max_cloud_fraction and spread < 0.15


# -- detection ---------------------------------------------------------------------------------
