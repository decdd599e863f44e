"""Training data and training of the learned cloud classifier (:mod:`skycast.detect.learned`).

**Twin samples** (what the shipped model is trained on): :func:`twin_training_samples`
renders synthetic-twin skies in randomised conditions -- a cumulus layer (cover 0-0.8,
optical depth 4-40, base 0.6-3.5 km, outer scale 1-10 km), a cirrus layer (cover 0-0.9,
optical depth 0.2-3, base 6-11 km), haze 0-0.7, stray light 0.03-0.2 and a sun 10-80 deg
from the zenith -- through a camera with a randomised 8-bit response
(:func:`skycast.twin.tone.random_tone`, JPEG quality 60-95), and samples pixels of the whole
fisheye frame and of square crops inside it (so that both whole frames and sky patches are
seen). Labels are the twin's truth classes (0 clear, 1 thin, 2 thick). Frames are rendered
for dates in 2021, which no evaluation day uses, with their own layer seeds.

**Labelled real images** (evaluation only, for licence reasons; see the package docs):
:func:`labelled_samples` turns images with binary masks (0 clear, 1 cloud) into the same
feature rows, cloud labelled as class 2.

:func:`train_booster` fits a LightGBM multiclass booster; :func:`model_metadata` makes the
sidecar JSON stored beside its text file.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np
import pandas as pd

from skycast.detect import NOT_SKY
from skycast.detect.features import FEATURE_NAMES, colour_features

__all__ = ["TRAIN_PARAMS", "cirrus_layer", "random_twin_scene", "random_daytime", "render_display_frame", "twin_frames",
           "twin_training_samples", "labelled_samples", "sample_pixels", "train_booster",
           "model_metadata", "train_twin_model", "COLOUR_FEATURES"]

TRAIN_PARAMS: dict[str, Any] = {
    "objective": "multiclass", "num_class": 3, "learning_rate": 0.1, "num_leaves": 31,
    "min_data_in_leaf": 200, "feature_fraction": 0.9, "bagging_fraction": 0.8,
    "bagging_freq": 1, "lambda_l2": 1.0, "verbose": -1, "num_threads": 2, "seed": 2014,
}
"""LightGBM parameters of the learned classifier."""
TRAIN_ROUNDS = 60
SHIPPED_PARAMS = {"max_bin": 63}
"""Overrides of :data:`TRAIN_PARAMS` for the shipped model (60 rounds)."""

_SITE = {"id": "twin-train", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}


def cirrus_layer(rng: np.random.Generator, *, cover: tuple[float, float] = (0.0, 0.9),
                 log_tau: bool = False) -> dict:
    """A random cirrus layer of a training scene: base 6-11 km, ``cover`` fraction, optical
    depth uniform over 0.2-3 (``log_tau``: log-uniform over 0.05-3), edge width 0.2-1,
    texture scale 5-30 km."""
    return {"id": "ci", "base_height_m": float(rng.uniform(6000, 11000)),
            "cover_fraction": float(rng.uniform(*cover)),
            "optical_depth": float(np.exp(rng.uniform(np.log(0.05), np.log(3.0)))) if log_tau
            else float(rng.uniform(0.2, 3.0)),
            "edge_width": float(rng.uniform(0.2, 1.0)),
            "texture_scale_m": float(rng.uniform(5000, 30000)),
            "velocity_ms": [12.0, 3.0], "grid_size": 256, "grid_spacing_m": 80.0,
            "seed": int(rng.integers(1000, 10**6))}


def random_twin_scene(rng: np.random.Generator, *, size_px: int = 320):
    """A twin scene with one USI-like camera and randomised layers and aerosol (docstring)."""
    from skycast.twin.scene import parse_scene

    layers = []
    if rng.random() < 0.8:
        layers.append({"id": "cu", "base_height_m": float(rng.uniform(600, 3500)),
                       "cover_fraction": float(rng.uniform(0.0, 0.8)),
                       "optical_depth": float(np.exp(rng.uniform(np.log(4), np.log(40)))),
                       "edge_width": float(rng.uniform(0.1, 0.6)),
                       "texture_scale_m": float(rng.uniform(1000, 10000)),
                       "velocity_ms": [5.0, 2.0], "grid_size": 512, "grid_spacing_m": 25.0,
                       "seed": int(rng.integers(1000, 10**6))})
    if rng.random() < 0.6:
        layers.append(cirrus_layer(rng))
    cam = {"id": "cam", "image_size": [size_px, size_px],
           "projection": str(rng.choice(["equisolid", "equidistant"])),
           "rotation_deg": float(rng.uniform(0, 360))}
    return parse_scene({
        "id": "train", "site": _SITE, "cameras": [cam], "layers": layers,
        "aerosol": {"haze": float(rng.uniform(0.0, 0.7)),
                    "stray_light": float(rng.uniform(0.03, 0.2)),
                    "linke_turbidity": float(rng.uniform(2.0, 5.0))},
        "seed": int(rng.integers(0, 10**6))})


def render_display_frame(scene, time, rng: np.random.Generator, *, tone=None,
                         jpeg_quality: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One twin frame as an 8-bit camera would store it, and its truth classes.

    Radiance through the true camera (sky, clouds, aureole, sun disc, stray light, lens
    blur), a camera response (``tone``; default random), 0.7 % multiplicative and 0.6-code
    additive noise, JPEG compression. Returns ((h, w, 3) uint8, (h, w) uint8 classes).
    """
    import cv2

    from skycast.twin.generate import radiance_image
    from skycast.twin.render import prepare_camera
    from skycast.twin.tone import camera_tone, random_tone
    from skycast.twin.truth import class_raster, cloud_contrast
    from skycast.twin.world import TwinWorld

    world = TwinWorld(scene)
    state = world.state(time)
    view = prepare_camera(scene.cameras[0])
    clear: list = []
    rgb, tr = radiance_image(view, state, scene, clear_out=clear)
    tone = random_tone(rng) if tone is None else tone
    disp = camera_tone(rgb, tone, valid=view.valid)
    disp *= 1.0 + 0.007 * rng.standard_normal(disp.shape).astype(np.float32)
    img = np.clip(np.rint(255 * disp + 0.6 * rng.standard_normal(disp.shape)), 0, 255)
    img = img.astype(np.uint8)
    img[~view.valid] = 0
    q = int(rng.integers(60, 96)) if jpeg_quality is None else int(jpeg_quality)
    ok, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, q])
    if ok:
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].copy()
    cls = class_raster(view, tr, thin_max=scene.thin_max_optical_depth,
                       contrast=cloud_contrast(rgb, clear[0]))
    return img, cls


def random_daytime(rng: np.random.Generator, year: int) -> tuple[pd.Timestamp | None, float]:
    """A random UTC time of ``year`` at the training site, local solar time 6:30-17:30
    (UTC-7.8 h), and the solar zenith angle [deg] then; ``(None, zenith)`` when the sun is
    not 10-80 deg from the zenith (the caller draws again)."""
    from skycast.camera.solar import sun_position

    day = pd.Timestamp(f"{year}-01-01", tz="UTC") + pd.Timedelta(days=int(rng.integers(0, 365)))
    t = day + pd.Timedelta(hours=float(rng.uniform(14.3, 25.3)))
    zen, _ = sun_position([t], _SITE["latitude"], _SITE["longitude"], _SITE["altitude_m"])
    z = float(zen[0])
    return (t if 10.0 <= z <= 80.0 else None), z


def twin_frames(n_frames: int, *, seed: int = 0, size_px: int = 320,
                year: int = 2021) -> Iterator[tuple[np.ndarray, np.ndarray, dict]]:
    """``n_frames`` randomised twin frames: (8-bit image, truth classes, info dict)."""
    rng = np.random.default_rng([seed, 9])
    done = 0
    for i in range(4 * n_frames):
        if done >= n_frames:
            return
        sc = random_twin_scene(rng, size_px=size_px)
        t, zen = random_daytime(rng, year)
        if t is None:
            continue
        img, cls = render_display_frame(sc, t, rng)
        if (cls != NOT_SKY).sum() < 100:
            continue
        done += 1
        yield img, cls, {"frame": i, "time": t.isoformat(), "layers": len(sc.layers),
                         "sun_zenith_deg": zen}


def sample_pixels(features: np.ndarray, labels: np.ndarray, valid: np.ndarray,
                  rng: np.random.Generator, n: int, *, balance: float = 0.5
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``n`` rows of ``features[valid]`` with labels; ``balance`` of them drawn equally
    per class, the rest uniformly (keeps rare thin cloud present without distorting priors)."""
    idx = np.flatnonzero(valid.ravel())
    if idx.size == 0:
        return np.empty((0, features.shape[-1]), np.float32), np.empty(0, np.uint8)
    lab = labels.ravel()[idx]
    pick = [rng.choice(idx, size=min(idx.size, int(n * (1 - balance))), replace=False)]
    classes = np.unique(lab)
    per = int(n * balance / max(1, len(classes)))
    for c in classes:
        ic = idx[lab == c]
        pick.append(rng.choice(ic, size=min(ic.size, per), replace=False))
    sel = np.concatenate(pick)
    f = features.reshape(-1, features.shape[-1])
    return f[sel].astype(np.float32), labels.ravel()[sel].astype(np.uint8)


def _crop(img, cls, rng):
    h, w = cls.shape
    r = 0.49 * min(h, w)
    side = int(rng.uniform(0.25, 0.6) * r)
    ang = rng.uniform(0, 2 * np.pi)
    d = rng.uniform(0.0, 0.55) * r
    cy, cx = h / 2 + d * np.sin(ang), w / 2 + d * np.cos(ang)
    y0, x0 = int(max(0, cy - side / 2)), int(max(0, cx - side / 2))
    return img[y0:y0 + side, x0:x0 + side], cls[y0:y0 + side, x0:x0 + side]


def twin_training_samples(n_frames: int, *, seed: int = 0, size_px: int = 320,
                          pixels_per_frame: int = 5000, crops_per_frame: int = 2,
                          frames: Iterable | None = None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Feature rows, labels and frame ids from randomised twin frames (module docstring).

    Returns
    -------
    X : (n, len(FEATURE_NAMES)) float32
    y : (n,) uint8 classes 0/1/2
    group : (n,) int frame index (for splits by frame)
    """
    rng = np.random.default_rng([seed, 11])
    xs, ys, gs = [], [], []
    it = frames if frames is not None else twin_frames(n_frames, seed=seed, size_px=size_px)
    for k, (img, cls, _info) in enumerate(it):
        views = [(img, cls)] + [_crop(img, cls, rng) for _ in range(crops_per_frame)]
        for j, (im, c) in enumerate(views):
            sky = c != NOT_SKY
            if sky.sum() < 50:
                continue
            f = colour_features(im, sky, encoding="display")
            n = pixels_per_frame if j == 0 else pixels_per_frame // 2
            x, y = sample_pixels(f, c, sky & np.isfinite(f).all(axis=2), rng, n)
            xs.append(x)
            ys.append(y)
            gs.append(np.full(y.size, k))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(gs)


def labelled_samples(items: Iterable[tuple[np.ndarray, np.ndarray]], *, seed: int = 0,
                     pixels_per_image: int = 5000, run_px: int = 400
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Feature rows from labelled 8-bit images with binary masks (1 cloud -> class 2).

    ``items`` yields ((h, w, 3) uint8 image, (h, w) mask of 0 clear / 1 cloud / 255 unknown).
    Images are brought to the learned model's run resolution first.
    """
    from skycast.detect.learned import features_at_run_resolution

    rng = np.random.default_rng([seed, 13])
    xs, ys, gs = [], [], []
    for k, (img, mask) in enumerate(items):
        m = np.asarray(mask)
        lab = np.where(m == 1, 2, np.where(m == 0, 0, NOT_SKY)).astype(np.uint8)
        f, sky = features_at_run_resolution(img, lab != NOT_SKY, run_px=run_px)
        if f.shape[:2] != lab.shape:
            import cv2

            lab = cv2.resize(lab, (f.shape[1], f.shape[0]), interpolation=cv2.INTER_NEAREST)
        x, y = sample_pixels(f, lab, sky & (lab != NOT_SKY), rng, pixels_per_image,
                             balance=0.0)
        xs.append(x)
        ys.append(y)
        gs.append(np.full(y.size, k))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(gs)


def train_booster(x: np.ndarray, y: np.ndarray, *, params: dict | None = None,
                  rounds: int = TRAIN_ROUNDS, features: tuple[str, ...] = FEATURE_NAMES):
    """A LightGBM multiclass booster (3 classes) on feature rows ``x`` (columns
    ``features``) and labels ``y``."""
    import lightgbm

    p = {**TRAIN_PARAMS, **(params or {})}
    ds = lightgbm.Dataset(np.asarray(x, np.float32), label=np.asarray(y, np.int32),
                          feature_name=list(features), free_raw_data=True)
    return lightgbm.train(p, ds, num_boost_round=rounds)


def model_metadata(*, training: dict, run_px: int, params: dict | None = None,
                   rounds: int = TRAIN_ROUNDS) -> dict:
    """The sidecar JSON of a trained model."""
    import lightgbm

    from skycast import __version__

    return {"features": list(FEATURE_NAMES), "run_px": int(run_px),
            "classes": {"0": "clear", "1": "thin", "2": "thick"},
            "lightgbm_version": lightgbm.__version__, "skycast_version": __version__,
            "params": {**TRAIN_PARAMS, **(params or {})}, "rounds": int(rounds),
            "training": training,
            "retrain": "skycast detect-train --out skycast/detect/models/learned_twin.txt"}


COLOUR_FEATURES = ("rbr", "nrbr", "saturation", "bg", "rbr_local")
"""Features of the shipped model: colour only. Texture and brightness features raised the
accuracy on twin frames but lowered it on real labelled patches (the twin's cloud texture and
brightness contrasts do not transfer; docs/DETECT.md)."""


def train_twin_model(*, n_frames: int = 60, size_px: int = 320, seed: int = 1,
                     sample_seed: int = 0, run_px: int = 200, pixels_per_frame: int = 800,
                     rounds: int = 40, features: tuple[str, ...] = COLOUR_FEATURES,
                     params: dict | None = None):
    """Render ``n_frames`` randomised twin frames, sample them and fit the model; the
    defaults are those of the shipped model.

    Returns ``(booster, meta)``; the caller writes ``booster.model_to_string()`` and the
    sidecar JSON ``meta`` (``skycast detect-train`` does).
    """
    frames = twin_frames(n_frames, seed=seed, size_px=size_px)
    x, y, _ = twin_training_samples(n_frames, seed=sample_seed, frames=frames,
                                    pixels_per_frame=pixels_per_frame)
    cols = [FEATURE_NAMES.index(f) for f in features]
    p = {**SHIPPED_PARAMS, **(params or {})}
    booster = train_booster(x[:, cols], y, params=p, rounds=rounds, features=features)
    meta = training_metadata(y, features=features, run_px=run_px, params=p, rounds=rounds,
                             n_frames=n_frames, size_px=size_px, seed=seed,
                             sample_seed=sample_seed, pixels_per_frame=pixels_per_frame)
    return booster, meta


def training_metadata(y: np.ndarray, *, features, run_px, params, rounds, n_frames, size_px,
                      seed, sample_seed, pixels_per_frame) -> dict:
    """The sidecar of a model trained by :func:`train_twin_model`."""
    meta = model_metadata(run_px=run_px, params=params, rounds=rounds, training={
        "source": "synthetic twin truth (skycast.detect.training.twin_frames)",
        "frames": int(n_frames), "frame_px": int(size_px), "seed": int(seed),
        "sample_seed": int(sample_seed), "pixels_per_frame": int(pixels_per_frame),
        "crops_per_frame": 2, "rows": int(np.asarray(y).size),
        "class_counts": np.bincount(np.asarray(y), minlength=3).tolist(), "year": 2021,
        "licence": "generated by skycast (BSD-3-Clause)"})
    meta["features"] = list(features)
    return meta
