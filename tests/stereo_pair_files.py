"""A twin stereo pair written as image files with a pair file (shared by storage and CLI tests).

The radiance of both cameras (:mod:`skycast.height.twin_pairs`) is written as 8-bit PNGs named
by their UTC time, the true camera models as calibration JSON files, instrument and site
configs in a configs folder, and a pair file that uses them (cloud mask: the RBR stand-in, threshold 0.955 for these gamma-encoded PNGs: clear sky 0.82-0.96, cloud 0.96-0.98).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from skycast.height.twin_pairs import layer, render_pair, stereo_scene
from skycast.times import to_naive_utc, to_utc

SIZE = 200
TIME = "2024-05-01T18:30:00Z"
STAMP = "2024-05-01-18-30-00"


def write_twin_pair(root: Path, *, baseline_m: float = 900.0, height_m: float = 1800.0,
                    time_offset_s: float = 0.0) -> dict:
    """Write the pair; returns paths (``pair``, ``configs``, ``data``) and the truth height."""
    from PIL import Image

    f1, f2 = render_pair(stereo_scene(baseline_m, [layer(height_m, "cumulus")], size_px=SIZE),
                         time=TIME)
    configs, data = root / "configs", root / "data"
    for sub in ("instruments", "sites", "calibrations", "pairs"):
        (configs / sub).mkdir(parents=True, exist_ok=True)
    (configs / "sites" / "twin.yaml").write_text(yaml.safe_dump(
        {"id": "twin-stereo", "latitude": 32.88, "longitude": -117.23, "altitude_m": 120}))
    scale = float(np.nanpercentile(np.r_[f1.radiance.ravel(), f2.radiance.ravel()], 99.5))
    cams = []
    for k, fr in enumerate((f1, f2), start=1):
        cid = f"cam{k}"
        (configs / "instruments" / f"{cid}.yaml").write_text(yaml.safe_dump({
            "id": cid, "site": "twin-stereo", "kind": "generic", "image_size": [SIZE, SIZE],
            "projection": "equisolid", "bit_depth": 8,
            "filename_time_regex": r"(?P<ts>\d{4}-\d{2}-\d{2}-\d{2}-\d{2}-\d{2})",
            "filename_time_format": "%Y-%m-%d-%H-%M-%S",
            "position_enu_m": list(fr.camera.position_enu_m)}))
        (configs / "calibrations" / f"{cid}.json").write_text(
            json.dumps(fr.camera.model.to_dict()))
        img = np.clip(np.nan_to_num(fr.radiance / scale) ** (1 / 2.2) * 255, 0, 255)
        folder = data / cid
        folder.mkdir(parents=True, exist_ok=True)
        stamp = STAMP if k == 1 or not time_offset_s else \
            f"2024-05-01-18-30-{int(time_offset_s):02d}"
        Image.fromarray(img.astype(np.uint8)).save(folder / f"{stamp}-{cid}.png")
        cams.append({"id": cid, "instrument": f"instruments/{cid}.yaml",
                     "calibration": {"source": "file", "path": f"calibrations/{cid}.json"},
                     "images": {"files": cid}})
    pair = {"id": "twin-files", "site": "sites/twin.yaml", "height_range_m": [300, 8000],
            "cloud_mask": {"source": "rbr", "threshold": 0.955}, "cameras": cams,
            "options": {"dp": {"max_size_px": 256}, "sgbm": {"max_size_px": 256}}}
    path = configs / "pairs" / "twin.yaml"
    path.write_text(yaml.safe_dump(pair))
    return {"pair": path, "configs": configs, "data": data, "height_m": height_m,
            "frames": (f1, f2)}


def write_twin_archive(url: str, *, times=("2024-05-01T18:30:00Z", "2024-05-01T18:31:00Z"),
                       baseline_m: float = 900.0, height_m: float = 1800.0,
                       pair_yaml: str | Path | None = None) -> dict:
    """A small archive like the twin's: image cubes of cam1/cam2 (HDR codes), their instrument
    configs, calibrations (the true models), truth class products; returns the pair file
    mapping (site by id, instruments from the archive) and the truth height. ``pair_yaml``:
    also write that mapping there as the pair file (its path returned as ``pair_path``)."""
    import xarray as xr

    from skycast.imaging.encode import to_uint16
    from skycast.storage.archive import Archive
    from skycast.storage.calibrations import store_calibration
    from skycast.twin.scene import instrument_config

    scene = stereo_scene(baseline_m, [layer(height_m, "cumulus")], size_px=SIZE)
    arc = Archive(url, "a")
    with arc.transaction("stereo test archive"):
        arc.ensure_site(scene.site)
        site = scene.site.id
        tt = to_utc(times, source="stereo test times")
        naive = to_naive_utc(tt)  # the archive's coordinates: naive, meaning UTC
        classes = {c.id: [] for c in scene.cameras}
        frames = {}
        for t in tt:
            f1, f2 = render_pair(scene, time=t.isoformat())
            frames[t] = (f1, f2)
        for k, cam in enumerate(scene.cameras):
            arc.ensure_image_cube(site, instrument_config(scene, cam), naive,
                                  height=SIZE, width=SIZE)
            for t, t_naive in zip(tt, naive, strict=True):
                fr = frames[t][k]
                codes, scale = to_uint16(np.nan_to_num(fr.radiance))
                arc.write_image(site, cam.id, t_naive, codes, scale_factor=scale)
                classes[cam.id].append(fr.cloud_class)
            model = frames[tt[0]][k].camera.model
            store_calibration(arc, site, cam.id, model, valid_from=tt[0].normalize(),
                              metrics={"rmse_px": 0.0}, source="true model")
            ds = xr.Dataset({"cloud_class": (("time", "y", "x"), np.stack(classes[cam.id]))},
                            coords={"time": ("time", naive.to_numpy("datetime64[ns]"),
                                             {"timezone": "UTC"})})
            arc.write_product(site, f"truth_cloud_class/{cam.id}", ds)
    pair = {"id": "twin-archive", "site": site, "archive": url, "height_range_m": [300, 8000],
            "time_tolerance_s": 1,
            "cloud_mask": {"source": "product", "name": "truth_cloud_class/{camera}"},
            "cameras": [{"id": c.id, "calibration": {"source": "archive"}}
                        for c in scene.cameras],
            "options": {"dp": {"max_size_px": 256}}}
    out = {"pair": pair, "height_m": height_m, "times": [t.isoformat() for t in tt],
           "site": site}
    if pair_yaml is not None:
        Path(pair_yaml).write_text(yaml.safe_dump(pair))
        out["pair_path"] = Path(pair_yaml)
    return out
