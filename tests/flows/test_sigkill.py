"""Real SIGKILLs of ``skycast ingest images`` / ``skycast ingest sensors`` at random moments.

Each CLI run adds data to a stored archive. It is killed after a random delay (uniform over the
duration of a clean run, measured first), then the archive must hold either exactly what it
held before (every stored key bit-identical) or the complete result of the run (killed after
its commit), never a part; previously stored values must be unchanged either way, and a rerun
must complete. The default suite kills one image ingest; the slow suite sweeps 12 moments of
each command.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from skycast.storage.archive import Archive
from skycast.storage.integrity import changed_keys, stored_digests

ROOT = Path(__file__).resolve().parents[2]
SITE_YAML = "id: syn\nlatitude: 32.9\nlongitude: -117.2\naltitude: 100\ncamera_timezone: UTC\n"
INST_YAML = (
    "id: cam\nsite: syn\nimage_size: [240, 180]\n"
    "filename_time_regex: '(?P<ts>\\d{8}_\\d{6})'\nfilename_time_format: '%Y%m%d_%H%M%S'\n"
)
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _pngs(folder: Path, minutes: list[int], seed: int) -> dict[int, np.ndarray]:
    folder.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    out = {}
    for m in minutes:
        a = rng.integers(0, 256, (180, 240, 3), dtype=np.uint8)
        Image.fromarray(a).save(folder / f"cam_20240601_{12 + m // 60:02d}{m % 60:02d}00.png",
                                compress_level=0)
        out[m] = a
    return out


def _csv(path: Path, start: str, n: int, value: float) -> None:
    t = pd.date_range(start, periods=n, freq="1s", tz="UTC")
    df = pd.DataFrame({"time": t.strftime("%Y-%m-%dT%H:%M:%SZ"),
                       "s1": np.full(n, value), "s2": np.arange(n, dtype=float)})
    df.to_csv(path, index=False)


def _images_cmd(tmp: Path, src: Path, url: str) -> list[str]:
    return [sys.executable, "-m", "skycast.flows.cli", "ingest", "images", str(src),
            "--archive", url, "--site-config", str(tmp / "site.yaml"),
            "--instrument-config", str(tmp / "inst.yaml")]


def _sensors_cmd(files: list[Path], url: str) -> list[str]:
    return [sys.executable, "-m", "skycast.flows.cli", "ingest", "sensors",
            *map(str, files), "--archive", url, "--format", "csv", "--site", "syn",
            "--network", "net", "--new-site"]


def _run(cmd) -> float:
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return time.perf_counter() - t0


def _kill_after(cmd, delay_s: float) -> int:
    proc = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        proc.wait(timeout=delay_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    return proc.returncode


class ImageCase:
    """4 stored images, then a run adding 12 (4 of them older than the stored ones)."""

    def __init__(self, tmp: Path):
        (tmp / "site.yaml").write_text(SITE_YAML)
        (tmp / "inst.yaml").write_text(INST_YAML)
        self.tmp = tmp
        self.first = _pngs(tmp / "a", [10, 11, 12, 13], 0)
        self.second = _pngs(tmp / "b", [0, 1, 2, 3, *range(14, 22)], 1)

    def prepare(self, url: str) -> None:  # in this process: the CLI's local engine
        from skycast.storage.configs import load_config
        from skycast.tasks.ingest import ingest_capture, plan_images, record_results

        site = load_config(self.tmp / "site.yaml", "site")
        inst = load_config(self.tmp / "inst.yaml", "instrument")
        plan = plan_images(url, site, inst, str(self.tmp / "a"))
        fork = plan.fork()
        res = [ingest_capture(url, site.id, inst.model_dump_json(), c, fork=fork)
               for c in plan.captures]
        record_results(plan, res, skip_bad=False)

    def cmd(self, url: str) -> list[str]:
        return _images_cmd(self.tmp, self.tmp / "b", url)

    def stored_ok(self, url: str) -> bool:
        ds = Archive(url, "r").images("syn", "cam")
        minutes = (ds.time.values - np.datetime64("2024-06-01T12:00")) // np.timedelta64(1, "m")
        want = {**self.first, **self.second}
        return all(np.array_equal(ds.image.values[j].astype(np.uint8), want[int(m)])
                   for j, m in enumerate(minutes) if int(m) in self.first)

    def complete(self, url: str) -> bool:
        a = Archive(url, "r")
        return (a.images("syn", "cam").sizes["time"] == 16
                and a.image_times("syn", "cam").size == 16)


class SensorCase:
    """One stored file, then a run merging two more (one of them from the day before)."""

    def __init__(self, tmp: Path):
        self.files = [tmp / "day2.csv", tmp / "day2b.csv", tmp / "day1.csv"]
        _csv(self.files[0], "2024-06-02T00:00:00", 600, 1.0)
        _csv(self.files[1], "2024-06-02T00:05:00", 600, 2.0)  # overlaps: newer wins
        _csv(self.files[2], "2024-06-01T00:00:00", 600, 3.0)  # late

    def prepare(self, url: str) -> None:
        from skycast.tasks.ingest import ingest_sensor_files

        ingest_sensor_files(url, "syn", "net", [str(self.files[0])], format="csv")

    def cmd(self, url: str) -> list[str]:
        return _sensors_cmd(self.files[1:], url)

    def stored_ok(self, url: str) -> bool:
        s = Archive(url, "r").sensors("syn", "net").load()
        day2 = s.sel(time=slice("2024-06-02T00:00:00", "2024-06-02T00:04:59"))
        return day2.sizes["time"] == 300 and bool((day2.ghi.sel(station="s1") == 1.0).all()) \
            and day2.ghi.sel(station="s2").values.tolist() == list(range(300))

    def complete(self, url: str) -> bool:
        s = Archive(url, "r").sensors("syn", "net").load()
        return s.sizes["time"] == 600 + 300 + 600


def _sweep(case, tmp: Path, n_kills: int, seed: int) -> dict:
    url0 = str(tmp / "clean.zarr")
    case.prepare(url0)
    duration = _run(case.cmd(url0))
    assert case.complete(url0)
    rng = np.random.default_rng(seed)
    out = {"kills": 0, "unchanged": 0, "complete": 0, "partial": 0, "stored_values_lost": 0,
           "reruns_completed": 0, "clean_run_s": round(duration, 2)}
    for k in range(n_kills):
        url = str(tmp / f"k{k}.zarr")
        case.prepare(url)
        before = stored_digests(Archive(url, "r"))
        rc = _kill_after(case.cmd(url), float(rng.uniform(0.0, duration)))
        out["kills"] += rc == -signal.SIGKILL
        diff = changed_keys(before, stored_digests(Archive(url, "r")))
        if diff == {"removed": [], "changed": [], "added": []}:
            out["unchanged"] += 1
        elif case.complete(url):
            out["complete"] += 1
        else:
            out["partial"] += 1
        out["stored_values_lost"] += int(not case.stored_ok(url)) + len(diff["removed"])
        _run(case.cmd(url))
        out["reruns_completed"] += int(case.complete(url) and case.stored_ok(url))
    return out


def _check(res: dict, n: int) -> None:
    assert res["partial"] == 0 and res["stored_values_lost"] == 0, res
    assert res["unchanged"] + res["complete"] == n and res["reruns_completed"] == n, res


def test_sigkill_sample(tmp_path):
    """One kill of an image ingest (about a minute: three CLI processes); the sensor CLI and
    the full sweeps are in the slow suite."""
    res = _sweep(ImageCase(tmp_path), tmp_path, 1, seed=1)
    _check(res, 1)


@pytest.mark.slow
@pytest.mark.timeout(3000)
@pytest.mark.parametrize("case", [ImageCase, SensorCase], ids=["images", "sensors"])
def test_sigkill_sweep(case, tmp_path, capsys):
    n = 12
    res = _sweep(case(tmp_path), tmp_path, n, seed=7)
    with capsys.disabled():
        print(f"\nSIGKILL sweep, ingest {case.__name__}: {res}")
    _check(res, n)
