"""The truth-removal check: the blind chain gives the same products with or without the twin's
ground truth in the archive (issue 21, docs/NIGHTLY.md "Blind by default").

Renders the demo's two scenes into one archive (``configs/twin/demo-sun-track.yaml`` on
2014-05-12, ``configs/twin/demo.yaml`` on 2014-05-13), copies it and deletes every truth group
(``<site>/products/truth*``) and truth sensor column (``*_true``) from the copy; then on both:

    skycast calibrate --site twin-ucsd --instrument usi1 --start 2014-05-12 --end 2014-05-12
    skycast calibrate --site twin-ucsd --instrument usi2 --start 2014-05-12 --end 2014-05-12
    skycast reprocess --config configs/nightly/example.yaml --start 2014-05-13 --end 2014-05-13 \\
        --stages detect,motion,height,forecast,verify --engine local --json

Both must exit 0, and every array under ``<site>/products/`` without ``truth`` in its path
(ledgers aside) must exist in both and be equal (integers exactly, floats to a relative 1e-6);
so must the attributes of every such group and array (wall-clock times live in ledgers only).

Usage::

    nice -n 10 python bench/truth_removal.py --work /tmp/truth-removal      # the demo scenes
    python bench/truth_removal.py --quick --work /tmp/truth-removal-tiny     # a tiny twin

Prints one JSON object: ``ok``, the paths removed, each run's exit status and stage states,
the comparison (``n_first`` / ``n_second`` arrays, ``only_first``, ``only_second``,
``different``, ``equal``, and the same under ``attrs`` for the attributes) and ``seconds``. ``--quick`` runs the same steps in this process
(the calibration through the nightly run's calibrate stage, which fits the same way) on the
scene of ``bench/truth_removal_tiny.py``; tests/flows/test_truth_removal.py runs it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STAGES = ["detect", "motion", "height", "forecast", "verify"]
DEMO = {"site": "twin-ucsd", "instruments": ["usi1", "usi2"], "cal_day": "2014-05-12",
        "day": "2014-05-13", "config": str(ROOT / "configs" / "nightly" / "example.yaml"),
        "scenes": [(str(ROOT / "configs" / "twin" / "demo-sun-track.yaml"), "2014-05-12"),
                   (str(ROOT / "configs" / "twin" / "demo.yaml"), "2014-05-13")]}


def _skycast() -> list[str]:
    exe = Path(sys.executable).with_name("skycast")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "skycast.flows.cli"]


def _cli(args: list[str], log: Path) -> tuple[int, str]:
    """Run ``skycast ARGS``; (exit status, stdout); stderr goes to ``log``."""
    with open(log, "a") as err:
        err.write(f"\n$ skycast {' '.join(args)}\n")
        err.flush()
        p = subprocess.run(_skycast() + args, stdout=subprocess.PIPE, stderr=err, text=True,
                           env={**os.environ, "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS":
                                os.environ.get("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS",
                                               "600")})
    return p.returncode, p.stdout


def render(url: str, scenes: list[tuple[str, str]]) -> None:
    """Every (scene, UTC day) into one archive, in this process (no Prefect, no cluster)."""
    from skycast.flows.twin import run_twin_generate_local

    for scene, day in scenes:
        run_twin_generate_local(scene, url, day, 1)


def copy_without_truth(url: str, blind: str, site: str) -> list[str]:
    """Copy the archive folder and delete the truth of ``site`` from the copy."""
    from skycast.storage.truth import remove_truth

    shutil.rmtree(blind, ignore_errors=True)
    shutil.copytree(url, blind)
    return remove_truth(blind, site)


def run_cli(url: str, spec: dict, log: Path) -> dict:
    """The documented commands on one archive: calibrate each instrument, then reprocess."""
    out: dict = {"calibrate": {}}
    for inst in spec["instruments"]:
        rc, _ = _cli(["calibrate", "--archive", url, "--site", spec["site"], "--instrument",
                      inst, "--start", spec["cal_day"], "--end", spec["cal_day"], "--json"], log)
        out["calibrate"][inst] = rc
    rc, txt = _cli(["reprocess", "--archive", url, "--config", spec["config"], "--start",
                    spec["day"], "--end", spec["day"], "--stages", ",".join(STAGES),
                    "--engine", "local", "--json"], log)
    out["reprocess"] = rc
    try:
        res = json.loads(txt.strip().splitlines()[-1]) if txt.strip() else {}
        out["stages"] = res["site_days"][0]["stages"]
    except (ValueError, KeyError, IndexError):
        out["stages"] = None
    out["ok"] = rc == 0 and all(v == 0 for v in out["calibrate"].values())
    return out


def run_local(url: str, spec: dict) -> dict:
    """The same steps in this process: the nightly calibrate stage on the calibration day (the
    fit of ``skycast calibrate``), then the reprocessing stages."""
    from skycast.flows.nightly import run_nightly_local

    cal = run_nightly_local(url, spec["config"], spec["cal_day"], spec["cal_day"],
                            stages=["calibrate"])
    res = run_nightly_local(url, spec["config"], spec["day"], spec["day"], stages=STAGES)
    st = res["site_days"][0]["stages"]
    return {"calibrate": cal["site_days"][0]["stages"], "stages": st,
            "ok": all(v == "done" for v in st.values())}


def compare(url: str, blind: str, site: str) -> dict:
    """:func:`skycast.truth.compare_arrays` of the non-truth product arrays of both, with
    ``attrs``: :func:`skycast.truth.compare_attrs` of their groups' and arrays' attributes
    (no wall-clock time outside the ledgers, nothing said differently without the truth)."""
    from skycast.storage.archive import Archive
    from skycast.storage.truth import product_arrays, product_attrs
    from skycast.truth import compare_arrays, compare_attrs

    a, b = Archive(url, "r"), Archive(blind, "r")
    out = compare_arrays(product_arrays(a, site), product_arrays(b, site))
    out["attrs"] = compare_attrs(product_attrs(a, site), product_attrs(b, site))
    return out


def check(work: str | Path, *, quick: bool = False) -> dict:
    """Run the whole check under ``work``; the JSON-able result (module docstring)."""
    t0 = time.perf_counter()
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    if quick:
        from bench import truth_removal_tiny as tiny

        f = tiny.write_files(work / "configs")
        spec = {"site": tiny.SITE, "instruments": ["u1", "u2"], "cal_day": tiny.CAL_DAY,
                "day": tiny.DAY, "config": f["config"],
                "scenes": [(f["sun_track"], tiny.CAL_DAY), (f["scene"], tiny.DAY)]}
    else:
        spec = DEMO
    url, blind = str(work / "with-truth.zarr"), str(work / "without-truth.zarr")
    shutil.rmtree(url, ignore_errors=True)
    render(url, spec["scenes"])
    t_render = time.perf_counter() - t0
    removed = copy_without_truth(url, blind, spec["site"])
    runs = {}
    for name, u in (("with_truth", url), ("without_truth", blind)):
        runs[name] = run_local(u, spec) if quick else run_cli(u, spec, work / f"{name}.log")
    cmp_ = compare(url, blind, spec["site"])
    at = cmp_["attrs"]
    ok = (all(r["ok"] for r in runs.values()) and not cmp_["only_first"]
          and not cmp_["only_second"] and not cmp_["different"] and cmp_["equal"] > 0
          and not at["only_first"] and not at["only_second"] and not at["different"])
    return {"ok": ok, "site": spec["site"], "removed": removed, "runs": runs,
            "comparison": cmp_, "render_s": round(t_render, 1),
            "seconds": round(time.perf_counter() - t0, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default="out/truth-removal", help="working folder (archives, "
                    "logs of the commands)")
    ap.add_argument("--quick", action="store_true", help="the tiny twin, in this process")
    a = ap.parse_args()
    res = check(a.work, quick=a.quick)
    print(json.dumps(res, indent=1))
    sys.exit(0 if res["ok"] else 1)


if __name__ == "__main__":
    main()
