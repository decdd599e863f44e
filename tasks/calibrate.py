"""Prefect tasks of the calibration flows (thin wrappers around ``skycast.camera``)."""

from __future__ import annotations

from functools import lru_cache

from prefect import task

from skycast.times import to_utc


@lru_cache(maxsize=4)
def _truth_and_arc(image_w: int, image_h: int, date: str, step_s: float):
    from skycast.camera.uncertainty import seed_case3_truth, synthetic_arc

    truth = seed_case3_truth((image_w, image_h))
    return truth, synthetic_arc(truth, date=date, step_s=step_s)


def monte_carlo_chunk_fn(sigma_px: float, seed: int, first: int, n_trials: int, *,
                         select: str = "bic", date: str = "2013-05-13",
                         step_s: float = 30.0) -> dict[str, list[float]]:
    """Trials ``first .. first + n_trials - 1`` of the section 3.6.3 experiment at one sigma.

    Returns plain lists (one float per trial and field) so results travel between workers.
    """
    from skycast.camera.uncertainty import run_trials

    truth, arc = _truth_and_arc(2048, 2048, date, step_s)
    out = run_trials(truth, arc, sigma_px, seed, n_trials, first=first, select=select)
    return {k: [float(x) for x in v] for k, v in out.items()}


monte_carlo_chunk = task(monte_carlo_chunk_fn, name="calibration-monte-carlo-chunk")


def _finished(arc, site: str, instrument: str):
    """The finished slots of an image cube in time order and their times (UTC): what
    ``arc.images(site, instrument)`` carries as ``slot`` and ``time``, without opening the cube
    as a dataset."""
    slots = arc.finished_slots(site, instrument)
    return slots, to_utc(arc.image_times(site, instrument)[slots], source="image times",
                         timezone="UTC")


def detect_sun_window_fn(archive: str, site: str, instrument: str, start: str, end: str, *,
                         kind: str = "hdr", min_confidence: float = 0.5
                         ) -> list[dict[str, float | str]]:
    """Detect the sun in every archived image of ``site/instrument`` in [start, end] (UTC).

    Returns one record per accepted detection: ``time_utc`` (ISO), ``x_px``, ``y_px``,
    ``confidence``.
    """
    import numpy as np
    import pandas as pd

    from skycast.camera.sun import detect_sun
    from skycast.storage.archive import Archive

    arc = Archive(archive, mode="r")
    t0 = pd.Timestamp(start, tz="UTC")
    t1 = pd.Timestamp(end, tz="UTC") + pd.Timedelta(days=1)
    slots, tt = _finished(arc, site, instrument)
    sel = np.flatnonzero((tt >= t0) & (tt < t1))
    # the stored codes of each slot straight from its chunk (no lazy-array graph per image);
    # the detector takes the uint16 codes as they are (it is scale-free, seed appendix 3.1)
    arr = arc.root[f"{site}/images/{instrument}/image"]
    out = []
    for i in sel:
        img = np.asarray(arr[int(slots[i])])
        det = detect_sun(img, kind=kind)
        if det.ok and det.confidence >= min_confidence:
            out.append({"time_utc": tt[i].isoformat(), "x_px": float(det.x_px),
                        "y_px": float(det.y_px), "confidence": float(det.confidence)})
    return out


detect_sun_window = task(detect_sun_window_fn, name="calibration-detect-sun", retries=1)


def image_circle_fn(archive: str, site: str, instrument: str, start: str, end: str
                    ) -> tuple[float, float, float] | None:
    """Hough image circle (centre x, y and radius [px], eqs. 3.20-3.21) of the archived image
    nearest the middle of [start, end]; None when there is no image or no circle is found."""
    import numpy as np
    import pandas as pd

    from skycast.camera.initial import hough_image_circle
    from skycast.errors import BadInputError
    from skycast.storage.archive import Archive

    arc = Archive(archive, mode="r")
    slots, tt = _finished(arc, site, instrument)
    if slots.size == 0:
        return None
    mid = pd.Timestamp(start, tz="UTC") + (pd.Timestamp(end, tz="UTC") + pd.Timedelta(days=1)
                                           - pd.Timestamp(start, tz="UTC")) / 2
    i = int(np.argmin(np.abs((tt - mid).total_seconds())))
    img = np.asarray(arc.root[f"{site}/images/{instrument}/image"][int(slots[i])], dtype=float)
    try:
        return hough_image_circle(img)
    except BadInputError:
        return None


image_circle = task(image_circle_fn, name="calibration-image-circle")


def fit_and_store_fn(archive: str, site: str, instrument: str, records: list[dict],
                     *, projection: str, image_size: tuple[int, int], mirrored: bool,
                     latitude: float, longitude: float, altitude: float, valid_from: str,
                     source: str, circle: tuple[float, float, float] | None = None,
                     track_threshold: float | None = None) -> dict:
    """Fit the camera model to detections, check drift against the stored calibration,
    store the new calibration and return its summary (no pixel arrays).

    ``circle``: the Hough image circle (x, y, radius) used to initialise K (eqs. 3.20-3.21);
    None starts from the frame centre and inscribed circle."""
    import warnings

    import numpy as np
    import pandas as pd

    from skycast.camera.calibrate import calibrate
    from skycast.camera.solar import solar_day_labels, sun_position
    from skycast.camera.track import (
        MIN_TRACK_POINTS,
        DriftWarning,
        daily_track_inliers,
        drift_check,
    )
    from skycast.errors import BadInputError
    from skycast.storage.calibrations import list_calibrations, load_calibration, store_calibration

    if len(records) < MIN_TRACK_POINTS:
        raise BadInputError(f"{archive}:{site}/{instrument}",
                            f"only {len(records)} usable sun detections in {source}; "
                            f"need {MIN_TRACK_POINTS}")
    df = pd.DataFrame(records)
    t = pd.DatetimeIndex(pd.to_datetime(df["time_utc"], utc=True))
    # false suns (bright saturated cloud) do not follow the smooth daily track: drop them
    on_track = daily_track_inliers(df["x_px"], df["y_px"], t, longitude, image_size,
                                   threshold_px=track_threshold)
    n_off_track = int((~on_track).sum())
    df, t = df[on_track].reset_index(drop=True), t[on_track]
    if len(df) < MIN_TRACK_POINTS:
        raise BadInputError(f"{archive}:{site}/{instrument}",
                            f"only {len(df)} sun detections on a smooth track in {source} "
                            f"({n_off_track} off it); need {MIN_TRACK_POINTS}")
    zen, az = sun_position(t, latitude, longitude, altitude)
    drift = None
    if list_calibrations(archive, site, instrument):
        old, entry = load_calibration(archive, site, instrument, at=t[-1])
        ref = float(entry["metrics"].get("rmse_px") or np.nan)
        if np.isfinite(ref):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", DriftWarning)
                drift = drift_check(old, df["x_px"], df["y_px"], zen, az,
                                    solar_day_labels(t, longitude), reference_rmse_px=ref)
            for w in caught:
                warnings.warn(w.message, DriftWarning, stacklevel=2)
    res = calibrate(df["x_px"].to_numpy(), df["y_px"].to_numpy(), zen, az,
                    projection=projection, image_size=tuple(image_size), mirrored=mirrored,
                    reject_outliers=5.0,
                    center_xy_px=None if circle is None else (circle[0], circle[1]),
                    radius_px=None if circle is None else circle[2])
    # the reference for later drift checks: the error on the points that entered the fit
    metrics = {"rmse_px": res.rmse_used_px, "mae_px": res.mae_px, "std_px": res.std_px,
               "rmse_all_px": res.rmse_px, "n_points": res.n_used, "stage": res.stage,
               "n_off_track": n_off_track}
    cid = store_calibration(archive, site, instrument, res.model, valid_from=valid_from,
                            metrics=metrics, source=source)
    return {"calibration_id": cid, **metrics, "drift": drift, "image_circle": circle,
            "model": res.model.to_dict()}


fit_and_store = task(fit_and_store_fn, name="calibration-fit-and-store")
