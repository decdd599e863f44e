"""The nightly run: config, solar days, checkpoints and resume, the site-day lock, the CLI."""

from __future__ import annotations

import json
import os

import pandas as pd
import pytest
from typer.testing import CliRunner

from skycast.camera.solar import solar_day_labels
from skycast.errors import ConfigError
from skycast.flows.cli import app
from skycast.flows.nightly import run_nightly_local
from skycast.nightly_config import NightlyConfig, solar_day_window
from skycast.storage import nightly_state as state
from skycast.storage.archive import Archive
from skycast.storage.configs import default_configs_dir, load_config
from skycast.tasks import nightly as tn
from tests.flows.nightly_helpers import DAY, SITE, write_config


def test_config_model_refuses_unknown_keys_and_unsafe_ids(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("sites: [{id: a, sources: [], colour: red}]\n")
    with pytest.raises(ConfigError, match="colour"):
        load_config(p, NightlyConfig)
    p.write_text("- a\n- b\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(p, NightlyConfig)
    p.write_text("sites: [{id: ../etc}]\n")
    with pytest.raises(ConfigError, match="id"):
        load_config(p, NightlyConfig)
    p.write_text("sites: [{id: a}]\nstages: [ingest, warp]\n")
    with pytest.raises(ConfigError, match="stages"):
        load_config(p, NightlyConfig)
    cfg = load_config(default_configs_dir() / "nightly" / "example.yaml", NightlyConfig)
    assert cfg.stages[0] == "ingest" and cfg.stages[-1] == "report"


@pytest.mark.parametrize("lon", [-117.23, 0.0, 103.68, 179.0])
def test_solar_day_window_is_the_inverse_of_the_calibration_labels(lon):
    s, e = solar_day_window("2024-05-01", lon)
    assert (e - s) == pd.Timedelta(days=1)
    inside = pd.DatetimeIndex([s, s + pd.Timedelta(hours=12), e - pd.Timedelta(seconds=1)])
    assert set(solar_day_labels(inside, lon)) == {"2024-05-01"}
    outside = pd.DatetimeIndex([s - pd.Timedelta(seconds=1), e])
    assert list(solar_day_labels(outside, lon)) == ["2024-04-30", "2024-05-02"]


def _digest(url: str) -> dict:
    return state.content_digest(Archive(url, "r"), SITE)


def test_interrupted_run_resumes_and_equals_an_uninterrupted_one(tmp_path, monkeypatch,
                                                                  caplog):
    import logging

    caplog.set_level(logging.WARNING, logger="skycast")  # whatever an earlier -q test set
    cfg = write_config(tmp_path)
    ref = str(tmp_path / "ref.zarr")
    out = run_nightly_local(ref, cfg, DAY, DAY)
    st = out["site_days"][0]["stages"]
    assert st["ingest"] == st["detect"] == st["motion"] == st["report"] == "done"
    # height, forecast and verify skip, saying why: no pair, no domain, no forecast product
    assert st["height"] == st["forecast"] == st["verify"] == "done"
    assert "forecast skipped: no domain configured" in caplog.text
    assert "verify skipped" in caplog.text
    ref_digest = _digest(ref)
    assert any("cloud_class" in k for k in ref_digest) and any("motion" in k for k in ref_digest)

    url = str(tmp_path / "cut.zarr")
    real_motion = tn.STAGE_FUNCS["motion"]

    def boom(ctx):
        raise RuntimeError("injected failure in motion")

    monkeypatch.setitem(tn.STAGE_FUNCS, "motion", boom)
    with pytest.raises(RuntimeError, match="injected"):
        run_nightly_local(url, cfg, DAY, DAY)
    arc = Archive(url, "r")
    s = state.read_state(arc, SITE, DAY)
    assert set(s["checkpoints"]) == {"ingest", "calibrate", "detect"}
    assert s["lock"] is None  # released on the way out
    cp = s["checkpoints"]["detect"]
    assert cp["code_version"] and cp["config_hash"] and cp["inputs"]["upstream"]
    assert not arc._has(f"{SITE}/products/motion/u1")

    calls = []
    monkeypatch.setitem(tn.STAGE_FUNCS, "motion", lambda ctx: calls.append(1) or real_motion(ctx))
    monkeypatch.setitem(tn.STAGE_FUNCS, "ingest", lambda ctx: pytest.fail("ingest redone"))
    out = run_nightly_local(url, cfg, DAY, DAY)
    st = out["site_days"][0]["stages"]
    assert st["ingest"] == st["calibrate"] == st["detect"] == "resumed"
    assert st["motion"] == "done" and calls == [1]
    assert _digest(url) == ref_digest  # bit for bit, except wall-clock fields

    # a changed stage option changes the key: detect and everything after it run again
    text = open(cfg).read().replace("sources:", "options: {detect: {csl_refresh: false}}\n"
                                    "  sources:")
    open(cfg, "w").write(text)
    out = run_nightly_local(url, cfg, DAY, DAY, stages=["ingest", "detect"])
    assert out["site_days"][0]["stages"] == {"ingest": "resumed", "detect": "done"}


def test_site_day_lock_refuses_a_second_run_and_takes_over_stale_ones(tmp_path):
    cfg = write_config(tmp_path, stages=["report"])
    url = str(tmp_path / "a.zarr")
    cj = load_config(cfg, NightlyConfig).model_dump_json()
    arc = Archive(url, "a")
    other = {**state.new_owner(), "owner": "otherhost:1:abcd", "host": "otherhost"}
    state.acquire_lock(arc, SITE, DAY, other)
    with pytest.raises(state.SiteDayLockedError, match="being processed by another nightly "
                       "run .owner otherhost:1:abcd"):
        tn.run_site_day(url, cj, SITE, DAY)
    # stale: its heartbeat is older than lock_stale_s
    lock = {**other, "acquired": "2020-01-01T00:00:00+00:00",
            "heartbeat": "2020-01-01T00:00:00+00:00"}
    Archive(url, "a").update_attrs(state.state_path(SITE, DAY), {"lock": json.dumps(lock)})
    out = tn.run_site_day(url, cj, SITE, DAY)
    assert "heartbeat" in out["lock_takeover"] and out["stages"]["report"]["status"] == "done"
    # same host, owner process gone (a SIGKILLed run): taken over at once
    dead = {**state.new_owner(), "pid": 2 ** 22 + 12345}
    state.acquire_lock(Archive(url, "a"), SITE, "2024-05-02", dead)
    out = tn.run_site_day(url, cj, SITE, "2024-05-02")
    assert "no longer exists" in out["lock_takeover"]
    assert state.read_state(Archive(url, "r"), SITE, "2024-05-02")["lock"] is None


def test_a_stage_longer_than_the_staleness_limit_keeps_its_lock(tmp_path, monkeypatch):
    """The lock's heartbeat is renewed while a stage runs: a stage taking 3 s under a 1.2 s
    staleness limit is not taken over by a second run, and checkpoints never race a beat."""
    import time

    cfg = write_config(tmp_path, stages=["report"], lock_stale_s=1.2)
    url = str(tmp_path / "a.zarr")
    cj = load_config(cfg, NightlyConfig).model_dump_json()
    other = {**state.new_owner(), "owner": "otherhost:1:abcd", "host": "otherhost"}
    seen = []
    real = tn.STAGE_FUNCS["report"]

    def slow_report(ctx):
        for _ in range(3):
            time.sleep(1.0)
            with pytest.raises(state.SiteDayLockedError, match="being processed"):
                state.acquire_lock(Archive(url, "a"), SITE, DAY, other, stale_s=1.2)
            lock = state.read_state(Archive(url, "r"), SITE, DAY)["lock"]
            seen.append((pd.Timestamp.now("UTC") - pd.Timestamp(lock["heartbeat"]))
                        .total_seconds())
        return real(ctx)

    monkeypatch.setitem(tn.STAGE_FUNCS, "report", slow_report)
    out = tn.run_site_day(url, cj, SITE, DAY)
    assert out["stages"]["report"]["status"] == "done" and len(seen) == 3
    assert max(seen) < 1.2, seen  # beats every 0.3 s (a quarter of the limit)
    assert state.read_state(Archive(url, "r"), SITE, DAY)["lock"] is None


def test_two_runs_taking_the_lock_at_the_same_moment_one_is_refused(tmp_path, monkeypatch):
    url = str(tmp_path / "a.zarr")
    Archive(url, "a").ensure_site(SITE)
    oa, ob = state.new_owner(), {**state.new_owner(), "owner": "x:2:y"}
    real_now = state._now
    calls = []

    def racing_now():
        # run b takes the lock after run a has read "no lock" and before a commits
        if not calls:
            calls.append(1)
            monkeypatch.setattr(state, "_now", real_now)
            state.acquire_lock(Archive(url, "a"), SITE, DAY, ob)
        return real_now()

    monkeypatch.setattr(state, "_now", racing_now)
    with pytest.raises(state.SiteDayLockedError, match="same moment"):
        state.acquire_lock(Archive(url, "a"), SITE, DAY, oa)
    assert calls == [1]
    assert state.read_state(Archive(url, "r"), SITE, DAY)["lock"]["owner"] == "x:2:y"


def test_reprocess_cli_usage_errors_and_json(tmp_path):
    cfg = write_config(tmp_path, stages=["report"])
    url = str(tmp_path / "a.zarr")
    r = CliRunner().invoke(app, ["reprocess", "--archive", url, "--config", cfg, "--start",
                                 "2024-05-02", "--end", "2024-05-01"])
    assert r.exit_code == 2 and "before" in r.output
    r = CliRunner().invoke(app, ["reprocess", "--archive", url, "--config", cfg, "--start",
                                 DAY, "--end", DAY, "--stages", "ingest,warp"])
    assert r.exit_code == 2 and "warp" in r.output
    r = CliRunner().invoke(app, ["reprocess", "--archive", url, "--config", cfg, "--start",
                                 DAY, "--end", DAY, "--sites", "nope"])
    assert r.exit_code == 1 and "not in the nightly config" in r.output
    r = CliRunner().invoke(app, ["reprocess", "--archive", url, "--config", cfg, "--start",
                                 DAY, "--end", "2024-05-02", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert [(d["day"], d["stages"]) for d in out["site_days"]] == [
        ("2024-05-01", {"report": "done"}), ("2024-05-02", {"report": "done"})]
    assert os.path.isdir(url)


def test_calibration_refits_when_due_and_drift_checks_the_next_day(tmp_path):
    """A clear sun-track day (one image every 20 min) calibrates the camera (seed 3.6); the
    next day the stored model passes the drift check on that day's detections and is kept,
    unless ``refresh_days`` says it is due by age."""
    import yaml

    scene = {"id": "track", "site": {"id": "track-site", "latitude": 32.88,
                                     "longitude": -117.23, "altitude_m": 120},
             "cadence_s": 1200, "start_hour_utc": 15.0, "hours": 9, "seed": 3,
             "cameras": [{"id": "u1", "kind": "usi", "image_size": [128, 128]}],
             "layers": [{"id": "cu", "base_height_m": 1500, "cover_fraction": 0.0,
                         "grid_size": 256, "seed": 1}],
             "stations": [{"id": "s1", "position_enu_m": [0, 0, 0]}]}
    (tmp_path / "track.yaml").write_text(yaml.safe_dump(scene))
    cfg = {"sites": [{"id": "track-site", "sources": [{"kind": "twin",
                                                       "scene": str(tmp_path / "track.yaml")}]}],
           "stages": ["ingest", "calibrate"]}
    (tmp_path / "n.yaml").write_text(yaml.safe_dump(cfg))
    url = str(tmp_path / "a.zarr")
    run_nightly_local(url, str(tmp_path / "n.yaml"), "2024-05-01", "2024-05-02")
    arc = Archive(url, "r")
    c1 = state.checkpoints(arc, "track-site", "2024-05-01")["calibrate"]["result"]["u1"]
    c2 = state.checkpoints(arc, "track-site", "2024-05-02")["calibrate"]["result"]["u1"]
    assert c1["status"] == "refitted" and c1["due"] == "no calibration stored"
    assert c1["rmse_px"] < 1.0 and c1["n_points"] >= 12  # px on a 128 px image
    assert c2 == {"status": "current", "calibration_id": c1["calibration_id"]}
    cfg["sites"][0]["options"] = {"calibrate": {"refresh_days": 1}}
    (tmp_path / "n.yaml").write_text(yaml.safe_dump(cfg))
    run_nightly_local(url, str(tmp_path / "n.yaml"), "2024-05-02", "2024-05-02",
                      stages=["calibrate"])
    c2 = state.checkpoints(Archive(url, "r"), "track-site", "2024-05-02")["calibrate"]
    assert c2["result"]["u1"]["status"] == "refitted"
    assert "1.0 d old" in c2["result"]["u1"]["due"]


def test_versions_current_switches_only_when_complete_and_gc_removes_old_ones(tmp_path,
                                                                              monkeypatch):
    from skycast.storage import versions as V

    cfg = write_config(tmp_path, stages=["report"])
    url = str(tmp_path / "a.zarr")
    out = run_nightly_local(url, cfg, DAY, DAY)
    v1 = out["version"]["version"]
    arc = Archive(url, "r")
    assert [(v["version"], v["current"]) for v in V.list_versions(arc)] == [(v1, True)]
    # a run that fails part-way publishes nothing: current stays at v1
    monkeypatch.setitem(tn.STAGE_FUNCS, "report", lambda ctx: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        run_nightly_local(url, cfg, "2024-05-02", "2024-05-02")
    monkeypatch.undo()
    assert [v["current"] for v in V.list_versions(Archive(url, "r"))] == [True]
    cur = V.open_current(Archive(url, "r"))
    import zarr

    assert "2024-05-02" not in zarr.open_group(cur, mode="r")[f"{SITE}/nightly"]
    for day in ("2024-05-02", "2024-05-03"):
        run_nightly_local(url, cfg, day, day)
    vs = V.list_versions(Archive(url, "r"))
    assert len(vs) == 3 and [v["current"] for v in vs] == [False, False, True]
    r = CliRunner().invoke(app, ["info", url, "--json"])
    assert r.exit_code == 0 and len(json.loads(r.stdout)["versions"]) == 3
    r = CliRunner().invoke(app, ["gc", url, "--keep", "1", "--older-than-days", "0", "--json"])
    assert r.exit_code == 0, r.output
    g = json.loads(r.stdout)
    assert g["removed_versions"] == [vs[0]["version"], vs[1]["version"]]
    assert g["kept_versions"] == [vs[2]["version"]] and g["expired_snapshots"] > 0
    after = V.list_versions(Archive(url, "r"))
    assert [v["version"] for v in after] == [vs[2]["version"]] and after[0]["current"]
    # the archive still reads completely after the collection
    assert state.checkpoints(Archive(url, "r"), SITE, "2024-05-03")["report"]


def test_nightly_serve_makes_a_deployment_on_the_config_schedule(tmp_path, monkeypatch):
    from prefect.flows import Flow

    cfg = write_config(tmp_path, stages=["report"],
                       schedule={"cron": "15 4 * * *", "timezone": "Asia/Singapore"})
    seen = {}
    monkeypatch.setattr(Flow, "serve", lambda self, **kw: seen.update(kw, flow=self.name))
    # a server that answers (the refusal without one: tests/flows/test_cli_environment.py)
    import skycast.flows.cli_nightly as cli_nightly

    monkeypatch.setattr(cli_nightly, "_require_server", lambda: None)
    r = CliRunner().invoke(app, ["nightly", "serve", "--archive", str(tmp_path / "a.zarr"),
                                 "--config", cfg, "--sites", SITE])
    assert r.exit_code == 0, r.output
    assert seen["flow"] == "skycast-nightly" and seen["name"] == "skycast-nightly"
    (sched,) = seen["schedules"]
    assert sched.cron == "15 4 * * *" and sched.timezone == "Asia/Singapore"
    assert seen["parameters"]["sites"] == [SITE] and seen["parameters"]["config"] == cfg
    r = CliRunner().invoke(app, ["nightly", "serve", "--archive", "a.zarr", "--config",
                                 str(tmp_path / "missing.yaml")])
    assert r.exit_code == 2 and "no such file" in r.output, r.output  # usage: a missing file
