"""Motion tasks over a tiny twin archive: per-pair estimates, the filtered product, truth."""

import numpy as np
import pytest
import yaml

from skycast.errors import BadInputError
from skycast.storage.archive import Archive

SCENE = {
    "id": "motion-tiny", "site": {"id": "tiny", "latitude": 32.88, "longitude": -117.23,
                                  "altitude_m": 120},
    "cadence_s": 30, "start_hour_utc": 18.0, "hours": 0.05, "min_sun_elevation_deg": 10,
    "cameras": [{"id": "cam", "kind": "usi", "image_size": [160, 160],
                 "projection": "equisolid"}],
    "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.4,
                "texture_scale_m": 4000, "velocity_ms": [7.0, -4.0], "grid_size": 512,
                "grid_spacing_m": 30, "evolution_timescale_s": 1800, "seed": 4}],
    "ceilometers": [{"id": "ceil", "position_enu_m": [0, 0, 0]}],
    "seed": 7,
}


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    from skycast.flows.twin import run_twin_generate_local

    d = tmp_path_factory.mktemp("twin")
    scene = d / "scene.yaml"
    scene.write_text(yaml.safe_dump(SCENE))
    url = str(d / "a.zarr")
    run_twin_generate_local(str(scene), url, "2024-05-01", 1)
    return url


def test_motion_product_against_truth(twin):
    from skycast.tasks.motion import estimate_block, finish_motion, layer_height_for, plan_motion

    arc = Archive(twin, "r")
    h, src = layer_height_for(arc, "tiny", None, None, 1500.0)
    assert (h, src) == (1500.0, "configured")
    blocks = plan_motion(twin, "tiny", "cam", block_size=3)
    assert blocks[0][-1] == blocks[1][0]  # blocks overlap by one image
    recs = [r for b in blocks for r in estimate_block(twin, "tiny", "cam", b, method="ncc",
                                                      height_m=h, camera="truth")]
    n_img = arc.images("tiny", "cam").sizes["time"]
    assert len(recs) == n_img - 1
    summ = finish_motion(twin, "tiny", "cam", recs, method="ncc", height_m=h,
                         height_source=src, camera="truth")
    # mapped with the twin's true camera: truth-assisted, under a name that says so
    assert summ["product"] == "motion/cam_truth" and summ["truth_assisted"] == ["camera"]
    ds = Archive(twin, "r").product("tiny", "motion/cam_truth").load()
    assert ds.attrs["truth_assisted"] == '["camera"]' and "TRUTH" in ds.attrs["truth_note"]
    assert ds.attrs["camera_source"] == "truth"
    assert ds.sizes["time"] == n_img - 1 and ds.sizes["layer"] == 2
    assert ds["u"].attrs["units"] == "m s-1"
    ok = ds["flags"].values == 0
    assert ok.sum() >= 3 and summ["accepted"] == ok.sum()
    # truth (7, -4) m/s at 1500 m; a 160 px camera resolves the layer coarsely (one pixel is
    # about 40 m of cloud at the zenith): 15 % here, the 5 % acceptance runs on larger images
    # (tests/skycast/motion, bench/motion_skill.py)
    u, v = np.median(ds["u"].values[ok]), np.median(ds["v"].values[ok])
    assert np.hypot(u, v) == pytest.approx(np.hypot(7, -4), rel=0.15)
    assert np.degrees(np.arctan2(u, v)) == pytest.approx(np.degrees(np.arctan2(7, -4)), abs=5)


def test_missing_height_and_camera(twin, tmp_path):
    from skycast.tasks.motion import camera_model_for, layer_height_for

    arc = Archive(twin, "r")
    with pytest.raises(BadInputError, match="skycast calibrate"):
        camera_model_for(arc, "tiny", "cam", "calibration")
    # auto without a calibration: the nominal camera of the instrument config, not the truth
    nominal = camera_model_for(arc, "tiny", "cam", "auto")
    assert nominal.tilt_deg == 0.0 and nominal.rotation_deg == 0.0
    with pytest.raises(BadInputError, match="--height-m"):
        layer_height_for(arc, "tiny", None, None, -5.0)
    # per block, from data before its first image: the ceilometer's recent cloud base where
    # it saw cloud, else the assumed map height, labelled (never a later record)
    from skycast.tasks.motion import block_heights, heights_source, plan_motion

    blocks = plan_motion(twin, "tiny", "cam", block_size=3)
    hs = block_heights(arc, "tiny", blocks, None)
    assert len(hs) == len(blocks)
    for h, src in hs:
        assert ("ceilometer" in src and h == pytest.approx(1500, abs=60)) or (
            src.startswith("assumed") and h == 1500.0), (h, src)
    assert heights_source(hs)
    assert layer_height_for(arc, "tiny", None, None, 1234.0) == (1234.0, "configured")


def test_named_camera_sources_never_fall_back_to_another(twin):
    """A comparison names each instrument's geometry: ``nominal`` is the instrument config's
    (for motion and for detection alike), ``calibration`` without one is an error naming
    ``skycast calibrate``, the twin's truth is used only when named (motion), and detection
    refuses it (its product is stored under the blind name)."""
    from skycast.tasks.detect import camera_geometry
    from skycast.tasks.forecast_inputs import camera_model
    from skycast.tasks.motion import camera_model_for

    arc = Archive(twin, "r")
    nominal, desc = camera_model(arc, "tiny", "cam", "nominal")
    assert desc.startswith("nominal")
    assert camera_model_for(arc, "tiny", "cam", "nominal").to_dict() == nominal.to_dict()
    model, cid = camera_geometry(arc, "tiny", "cam", camera="nominal")
    assert cid == "nominal" and model.to_dict() == nominal.to_dict()
    with pytest.raises(BadInputError, match="skycast calibrate"):
        camera_geometry(arc, "tiny", "cam", camera="calibration")
    # the class product has no truth-named variant: detection never maps through truth
    with pytest.raises(BadInputError, match="class product is blind"):
        camera_geometry(arc, "tiny", "cam", camera="truth")
    from skycast.storage.cameras import truth_camera

    truth = camera_model_for(arc, "tiny", "cam", "truth")  # motion: only when named
    assert truth.to_dict() == truth_camera(arc, "tiny", "cam").to_dict()
    with pytest.raises(BadInputError, match="nominal"):
        camera_model_for(arc, "tiny", "cam", "sideways")


def test_a_window_replaces_its_own_span_and_keeps_the_others(tmp_path):
    """Reprocessing day by day (the nightly run, ``skycast reprocess``): each window's run
    writes its span of ``motion/<instrument>`` and leaves the other rows as stored, with the
    map height of each row."""
    from skycast.flows.twin import run_twin_generate_local
    from skycast.tasks.forecast_inputs import MotionSource
    from skycast.tasks.motion import estimate_block, finish_motion, plan_motion

    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(SCENE))
    url = str(tmp_path / "a.zarr")  # no motion product yet
    run_twin_generate_local(str(scene), url, "2024-05-01", 1)
    blocks = plan_motion(url, "tiny", "cam", block_size=3)
    first, second = blocks[0], [t for b in blocks[1:] for t in b]
    kw = {"method": "ncc", "camera": "auto", "height_source": "configured"}

    def run(times, h):  # no calibration stored: the instrument config's nominal camera
        recs = estimate_block(url, "tiny", "cam", times, method="ncc", height_m=h,
                              camera="auto")
        return finish_motion(url, "tiny", "cam", recs, height_m=h, **kw)

    assert run(first, 1500.0)["camera_source"] == "nominal"
    a = Archive(url, "r").product("tiny", "motion/cam").load()
    assert a.attrs["camera_source"] == "nominal" and "truth_assisted" not in a.attrs
    run(sorted(set(second)), 2000.0)
    both = Archive(url, "r").product("tiny", "motion/cam").load()
    n_first = a.sizes["time"]
    assert both.sizes["time"] == n_first + len(set(second)) - 1  # a pair per later image
    t = both["time"].values
    assert (np.diff(t.astype("int64")) > 0).all()  # time order, no repeats
    np.testing.assert_array_equal(both.isel(time=slice(0, n_first))["u"].values, a["u"].values)
    assert (both["map_height_m"].values[:n_first] == 1500.0).all()
    assert (both["map_height_m"].values[n_first:] == 2000.0).all()
    # the forecast scales each row's speed from its own map height
    ms = MotionSource(Archive(url, "r"), "tiny", "cam", max_age_s=1e9)
    i = int(np.flatnonzero(np.isfinite(a["u"].values))[0])
    got = ms.at(int(a["time"].values[i].astype("int64")), 3000.0)
    assert got[0] == pytest.approx(a["u"].values[i] * 2.0)

    # a rerun of the first window replaces exactly its rows: the values are as before (the
    # attributes describe the latest run)
    run(first, 1500.0)
    again = Archive(url, "r").product("tiny", "motion/cam").load()
    import xarray as xr

    xr.testing.assert_equal(again, both)
    assert again.attrs["cloud_base_height_m"] == 1500.0


def test_tsi_motion_sees_the_clouds_not_its_shadowband(tmp_path):
    """A TSI's shadowband and arm turn with the sun: a dark strip fixed in the image that
    block matching and optical flow would lock onto (near-zero motion). The band is masked
    from the map (seed section 2.2.2), so the TSI measures the layer's motion as the USI does."""
    from skycast.flows.twin import run_twin_generate_local
    from skycast.tasks.motion import estimate_block, plan_motion

    sc = dict(SCENE, hours=0.1, cameras=[{"id": "tsi", "kind": "tsi", "image_size": [240, 240]}])
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(sc))
    url = str(tmp_path / "a.zarr")
    run_twin_generate_local(str(scene), url, "2024-05-01", 1)
    times = sorted({t for b in plan_motion(url, "tiny", "tsi", block_size=30) for t in b})
    recs = estimate_block(url, "tiny", "tsi", times, method="dis", height_m=1500.0,
                          camera="nominal")  # a TSI is never sun-calibrated
    u = np.nanmedian([r["u_raw"] for r in recs])
    v = np.nanmedian([r["v_raw"] for r in recs])
    # truth (7, -4) m/s at 1500 m; the TSI's 240 px mirror image resolves it coarsely
    assert np.hypot(u, v) == pytest.approx(np.hypot(7, -4), rel=0.25), (u, v)
    assert np.degrees(np.arctan2(u, v)) == pytest.approx(np.degrees(np.arctan2(7, -4)), abs=15)


def test_cached_camera_views_follow_a_newer_calibration(twin, tmp_path):
    """The per-camera view directions are cached across blocks and heights (one 1000 px set
    is the costly part of a block), keyed by the camera model: a calibration stored later in
    the same process (the next day's refit in a reprocessing) maps with its own model."""
    import shutil

    import pandas as pd

    from skycast.camera.model import CameraModel
    from skycast.storage.calibrations import store_calibration
    from skycast.tasks import motion as M

    url = str(tmp_path / "a.zarr")
    shutil.copytree(twin, url)
    arc = Archive(url, "a")
    truth = M.camera_model_for(arc, "tiny", "cam", "truth")
    store_calibration(arc, "tiny", "cam", truth, valid_from=pd.Timestamp("2024-05-01", tz="UTC"))
    first = M._projector(url, "tiny", "cam", "calibration", 1500.0, 64)[0]
    assert M._projector(url, "tiny", "cam", "calibration", 1500.0, 64)[0] is first  # cached
    d = truth.to_dict()
    d["x0_px"] = float(d["x0_px"]) + 3.0  # a refit moves the optical centre
    store_calibration(arc, "tiny", "cam", CameraModel.from_dict(d),
                      valid_from=pd.Timestamp("2024-05-02", tz="UTC"))
    second = M._projector(url, "tiny", "cam", "calibration", 1500.0, 64)[0]
    assert second is not first
    assert second.model.to_dict()["x0_px"] == d["x0_px"]
    assert not np.array_equal(second.pixel_coords[0], first.pixel_coords[0])


def test_the_camera_is_looked_up_once_per_snapshot(twin, tmp_path, monkeypatch):
    """Blocks read from one committed snapshot look the camera up once; a commit (a new
    calibration) is a new snapshot and its camera is looked up again, and used."""
    import shutil

    import pandas as pd

    from skycast.camera.model import CameraModel
    from skycast.storage.calibrations import store_calibration
    from skycast.tasks import motion as M

    url = str(tmp_path / "a.zarr")
    shutil.copytree(twin, url)
    arc = Archive(url, "a")
    truth = M.camera_model_for(arc, "tiny", "cam", "truth")
    store_calibration(arc, "tiny", "cam", truth, valid_from=pd.Timestamp("2024-05-01", tz="UTC"))
    calls = []
    real = M._model_key
    monkeypatch.setattr(M, "_model_key", lambda *a: calls.append(a[1:]) or real(*a))
    times = M.plan_motion(url, "tiny", "cam", block_size=4)[:3]
    first = [M.estimate_block(url, "tiny", "cam", b, method="dis", height_m=1500.0,
                              camera="calibration") for b in times]
    assert len(calls) == 1
    d = truth.to_dict()
    d["x0_px"] = float(d["x0_px"]) + 3.0
    store_calibration(arc, "tiny", "cam", CameraModel.from_dict(d),
                      valid_from=pd.Timestamp("2024-05-02", tz="UTC"))
    again = M.estimate_block(url, "tiny", "cam", times[0], method="dis", height_m=1500.0,
                             camera="calibration")
    assert len(calls) == 2
    proj = M._projector(url, "tiny", "cam", "calibration", 1500.0, 256)[0]
    assert proj.model.to_dict()["x0_px"] == d["x0_px"]
    assert len(first[0]) == len(again)


def test_frame_ratio_map_equals_detect_frame_with_the_projector(twin):
    """The motion task remaps only the red-blue ratio (seed eq. 6.1) onto the cloud map, not the
    classes it does not use; its map and cloud fraction are those of ``detect_frame`` given the
    projector (the reference path), bit for bit, on every image of the twin."""
    import pandas as pd

    from skycast.detect.frame import detect_frame
    from skycast.tasks import motion as M

    arc = Archive(twin, "r")
    times = M.plan_motion(twin, "tiny", "cam", block_size=30)[0]
    proj, sky, kind, band = M._projector(twin, "tiny", "cam", "truth", 1500.0, 64)
    slots = M._finished_slots(arc, "tiny", "cam", times)
    reader = arc.slot_reader("tiny", "cam", slots)
    for t, s in zip(times, slots, strict=True):
        rgb = reader.radiance(s)[..., :3]
        got, cf = M._frame_of(rgb, reader.encoding(s), pd.Timestamp(t), proj, sky, band)
        ref = detect_frame(rgb, encoding=reader.encoding(s), sky=sky, projector=proj)
        assert np.isfinite(got).sum() > 100  # the map holds sky
        np.testing.assert_array_equal(got, ref.ratio_map)
        assert cf == ref.total_cloud_fraction


def test_layers_attached_in_parts_give_the_same_product(twin, tmp_path):
    """Layers split in a worker's part (``attach_layers``) and the rest in ``finish_motion``
    give the product that ``finish_motion`` alone writes, bit for bit; a record whose vectors
    were dropped is refused where its layers would be needed."""
    import shutil

    from skycast.tasks.motion import attach_layers, estimate_block, finish_motion, plan_motion

    blocks = plan_motion(twin, "tiny", "cam", block_size=2)
    import pandas as pd

    real = [r for b in blocks for r in estimate_block(twin, "tiny", "cam", b, method="dis",
                                                      height_m=1500.0, camera="truth")]
    # the day's pairs three times over, each copy three minutes later: 18 consecutive pairs
    span = pd.Timedelta(seconds=30 * len(real))
    recs = [{**r, "time": (pd.Timestamp(r["time"]) + c * span).isoformat()}
            for c in range(3) for r in real]
    assert len(recs) >= 16
    k = len(recs) // 2
    parts = attach_layers(recs[:k], first=True) + attach_layers(recs[k:], first=False)
    assert sum("layers" in r for r in parts) == len(recs) - 4  # the 2nd part's first four
    assert sum("vec_u" in r for r in parts) < len(recs)  # the middles' vectors dropped
    out = {}
    for tag, rr in (("alone", recs), ("parts", parts)):
        url = str(tmp_path / f"{tag}.zarr")
        shutil.copytree(twin, url)
        finish_motion(url, "tiny", "cam", rr, method="dis", height_m=1500.0,
                      height_source="configured", camera="truth")
        out[tag] = Archive(url, "r").product("tiny", "motion/cam_truth").load()
    assert np.isfinite(out["alone"]["layer_u"].values).any()
    assert out["alone"].identical(out["parts"])
    late = attach_layers(recs[k:], first=False)
    late[5] = {k2: v for k2, v in late[5].items() if k2 != "layers"}
    late = [r if i != 4 else {k2: v for k2, v in r.items() if not k2.startswith("vec_")}
            for i, r in enumerate(late)]
    with pytest.raises(ValueError, match="no vectors left"):
        finish_motion(str(tmp_path / "alone.zarr"), "tiny", "cam", recs[:k] + late,
                      method="dis", height_m=1500.0, height_source="configured",
                      camera="truth")
