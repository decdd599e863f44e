"""Training data and training of the HDR learned classifier (method ``learned_hdr``).

**Twin HDR frames**: :func:`hdr_twin_frames` renders synthetic-twin skies in randomised
conditions (:func:`hdr_twin_scene`: the layers and aerosol of
:func:`skycast.detect.training.random_twin_scene`, with the cirrus optical depth drawn
log-uniformly over 0.05-3 so that faint veils are seen, a cirrus layer added to half of the
scenes without one, a shortest exposure of 2-5 ms, 320 x 320 px) through the
USI-like camera exactly as the archive holds its images: the 12-bit raw Bayer bracket of
:func:`skycast.twin.sensor.expose_usi` (shot, read and dark noise, smear, fixed pattern),
merged by :func:`skycast.imaging.pipeline.process_raw_bracket` and encoded as uint16 codes
with a scale factor (saturated codes missing). Labels are the twin's truth classes (0 clear,
1 thin, 2 thick); the view directions are the true camera's. Frames are dated in 2021, which
no evaluation day uses, with their own layer seeds.

:func:`hdr_training_samples` samples feature rows of
:func:`skycast.detect.features.hdr_features` (pixels within 3 deg of the sun left out);
:func:`train_hdr_twin_model` renders, samples and fits the shipped model (``skycast
detect-train --kind hdr``).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from skycast.detect import NOT_SKY
from skycast.detect.features import HDR_FEATURE_NAMES, hdr_features
from skycast.detect.training import (
    cirrus_layer,
    random_daytime,
    random_twin_scene,
    sample_pixels,
    train_booster,
)

__all__ = ["HDR_TRAIN_PARAMS", "HDR_ROUNDS", "HDR_SIZES_PX", "hdr_twin_scene",
           "render_hdr_frame", "hdr_twin_frames", "hdr_training_samples",
           "train_hdr_twin_model"]

HDR_TRAIN_PARAMS = {"num_leaves": 31, "min_data_in_leaf": 100, "max_bin": 63,
                    "learning_rate": 0.2}
"""Overrides of :data:`skycast.detect.training.TRAIN_PARAMS` for the HDR model."""
HDR_ROUNDS = 40
"""Boosting rounds of the HDR model (at a learning rate of 0.2): chosen on the tuning days
against 100 rounds at 0.1, which cost 2-3 times the time per image for no real gain
(``python docs/tune_learned_hdr.py``, docs/DETECT.md)."""
HDR_SIZES_PX = (320,)
"""Frame sizes of the training frames [px], the size the model runs at (frames of 192-384 px
mixed: ``docs/tune_learned_hdr.py``)."""


def hdr_twin_scene(rng: np.random.Generator, *, size_px: int = 320):
    """A randomised twin scene with one USI-like camera (module docstring)."""
    from skycast.twin.scene import parse_scene

    d = random_twin_scene(rng, size_px=size_px).model_dump()
    d["layers"] = list(d["layers"])
    d["cameras"] = list(d["cameras"])
    for lay in d["layers"]:
        if lay["id"] == "ci":
            lay["optical_depth"] = float(np.exp(rng.uniform(np.log(0.05), np.log(3.0))))
    if not any(lay["id"] == "ci" for lay in d["layers"]) and rng.random() < 0.5:
        d["layers"].append(cirrus_layer(rng, cover=(0.1, 0.9), log_tau=True))
    d["cameras"][0]["base_exposure_s"] = float(rng.uniform(0.002, 0.005))
    return parse_scene(d)


def render_hdr_frame(scene, time) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                           float, float]:
    """One twin HDR frame as the archive stores it (module docstring).

    Returns
    -------
    radiance : (h, w, 3) float32, codes x scale factor, NaN where saturated
    truth : (h, w) uint8 classes 0/1/2/255
    zenith_deg, azimuth_deg : (h, w) float32 view directions (NaN outside the sky)
    sun_zenith_deg, sun_azimuth_deg : float
    """
    from skycast.imaging import encode, pipeline
    from skycast.twin.generate import render_frame
    from skycast.twin.render import prepare_camera
    from skycast.twin.sensor import fixed_pattern
    from skycast.twin.world import TwinWorld

    state = TwinWorld(scene).state(time)
    cam = scene.cameras[0]
    view = prepare_camera(cam)
    fixed = fixed_pattern(cam, seed=scene.seed)
    fr = render_frame(view, state, scene, fixed=fixed)
    rad = pipeline.process_raw_bracket(np.stack(fr.raw), cam.exposure_times_s,
                                       bayer_pattern=cam.bayer_pattern, full_scale=4095,
                                       dark=fixed[0], flat=fixed[1])
    codes, scale = encode.to_uint16(rad)
    img = codes.astype(np.float32) * np.float32(scale)
    img[(codes == 65535).any(axis=2)] = np.nan
    return (img, fr.cloud_class, view.zenith_deg, view.azimuth_deg,
            float(state.sun_zenith_deg), float(state.sun_azimuth_deg))


def hdr_twin_frames(n_frames: int, *, seed: int = 1, sizes_px: Iterable[int] = HDR_SIZES_PX,
                    year: int = 2021) -> Iterator[tuple]:
    """``n_frames`` randomised twin HDR frames (tuples of :func:`render_hdr_frame`), suns
    10-80 deg from the zenith."""
    rng = np.random.default_rng([seed, 19])
    sizes = list(sizes_px)
    done = 0
    for _ in range(4 * n_frames):
        if done >= n_frames:
            return
        sc = hdr_twin_scene(rng, size_px=int(rng.choice(sizes)))
        t, _ = random_daytime(rng, year)
        if t is None:
            continue
        frame = render_hdr_frame(sc, t)
        if (frame[1] != NOT_SKY).sum() < 100:
            continue
        done += 1
        yield frame


def hdr_training_samples(frames: Iterable[tuple], *, seed: int = 0,
                         pixels_per_frame: int = 4000, min_sun_deg: float = 3.0
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Feature rows (n, 19) float32, labels (n,) uint8 and frame ids (n,) of HDR frames."""
    rng = np.random.default_rng([seed, 23])
    xs, ys, gs = [], [], []
    for k, (img, cls, zen, az, sz, saz) in enumerate(frames):
        sky = (cls != NOT_SKY) & np.isfinite(zen)
        f = hdr_features(img, sky, zen, az, sz, saz)
        chi = f[..., HDR_FEATURE_NAMES.index("scattering_deg")]
        with np.errstate(invalid="ignore"):
            ok = sky & np.isfinite(f).all(axis=2) & (chi >= min_sun_deg)
        x, y = sample_pixels(f, cls, ok, rng, pixels_per_frame)
        xs.append(x)
        ys.append(y)
        gs.append(np.full(y.size, k))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(gs)


def train_hdr_twin_model(*, n_frames: int = 200, seed: int = 1, sample_seed: int = 0,
                         pixels_per_frame: int = 4000, rounds: int = HDR_ROUNDS,
                         run_px: int = 320, params: dict | None = None,
                         sizes_px: tuple[int, ...] = HDR_SIZES_PX):
    """Render ``n_frames`` twin HDR frames, sample them and fit the HDR model; the defaults
    are those of the shipped model. Returns ``(booster, meta)`` (meta: the sidecar JSON)."""
    from skycast.detect.training import model_metadata

    frames = hdr_twin_frames(n_frames, seed=seed, sizes_px=sizes_px)
    x, y, _ = hdr_training_samples(frames, seed=sample_seed, pixels_per_frame=pixels_per_frame)
    p = {**HDR_TRAIN_PARAMS, **(params or {})}
    booster = train_booster(x, y, params=p, rounds=rounds, features=HDR_FEATURE_NAMES)
    meta = model_metadata(run_px=run_px, params=p, rounds=rounds, training={
        "source": "synthetic twin truth, HDR frames (skycast.detect.training_hdr)",
        "frames": int(n_frames), "frame_px": list(sizes_px), "seed": int(seed),
        "sample_seed": int(sample_seed), "pixels_per_frame": int(pixels_per_frame),
        "rows": int(y.size), "class_counts": np.bincount(y, minlength=3).tolist(),
        "year": 2021, "licence": "generated by skycast (BSD-3-Clause)"})
    meta.update(kind="hdr", features=list(HDR_FEATURE_NAMES),
                retrain="skycast detect-train --kind hdr --out "
                        "skycast/detect/models/learned_hdr_twin.txt")
    return booster, meta
