"""SIGKILL and rerun of ``detect``, ``forecast``, ``evaluate``, ``compare`` and ``reprocess``.

Each verb runs as a real process (``python -m skycast.flows.cli``) against a copy of the stored
twin archive (``tests/forecast_twin.py``). First an uninterrupted run gives the reference; then,
for each kill, a fresh copy runs the same command and dies either at a random moment (SIGKILL
after a delay uniform over the clean run's duration) or inside a commit: the process's k-th
commit (k uniform over the commits the clean run made) arms a real-time timer
(``SKYCAST_FAULT_COMMIT_ALARM``, :func:`skycast.storage.damage.fault_alarm`) whose SIGALRM ends
it 0-50 ms later, inside icechunk's commit or just after it. The killed archive must still open,
and the rerun must finish with the reference's exit status and leave content equal to the
reference's, bit for bit except wall-clock fields (:func:`skycast.storage.nightly_state.
content_digest`). A random-moment kill whose delay fell after the run's end reached nothing: it is
drawn again within the duration of the run it just made, up to three times, so that every
kill is a real SIGKILL of a running process (``tries`` in its record).

Long runs (``LONG_VERBS``): ``stereo`` (``stereo-days`` of a small twin pair archive,
``tests/stereo_pair_files.py``, into a new height archive), ``twin`` (``twin generate`` of the
forecast twin's scene, the first stage ``skycast demo`` runs; the nightly it runs next is
``reprocess``, above) and ``siting`` (the HOPE-Melpitz study at population 24 x 15 generations,
its output folder compared file by file; it commits nothing, so it is killed at random moments
only). The default suite kills ``detect`` once inside a commit; the slow suite sweeps every
verb. ``python tests/flows/test_verb_kills.py --kills N`` runs the sweep on its own and
prints one line per kill and the total (``docs/ARCHIVE.md`` quotes it);
``python tests/flows/verb_corpus.py --kills N`` prints it in the corpus summary.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
SITE = "tiny"
DAY = "2024-05-01"
KILL_VERBS = ("detect", "forecast", "evaluate", "compare", "reprocess")
LONG_VERBS = ("stereo", "twin", "siting")
"""Verbs of long runs, each with its own input (:func:`long_base`)."""
NO_COMMIT_VERBS = {"siting"}  # writes files, no archive: killed at random moments only
VOLATILE_KEYS = ("seconds", "elapsed_s", "timings_s", "written", "created", "finished")


def _forecast_args(url: str, dom: str, inst: str = "tsi") -> list[str]:
    return ["forecast", "--archive", url, "--site", SITE, "--instrument", inst, "--domain",
            dom, "--camera", "nominal", "--classes", "truth", "--horizons-min", "0,1,2",
            "--engine", "local"]


def command(verb: str, url: str, dom: str, folder: Path) -> list[str]:
    """The verb's known-good command on the archive at ``url``."""
    if verb == "detect":
        return ["detect", "--archive", url, "--site", SITE, "--instrument", "cam", "--method",
                "hyta"]
    if verb == "forecast":
        return _forecast_args(url, dom)
    if verb == "evaluate":
        return ["evaluate", "--archive", url, "--site", SITE, "--instrument", "tsi",
                "--engine", "local", "--targets", "s0,s1,plant", "--truth"]
    if verb == "compare":
        exp = {"id": "kill-compare", "archive": url, "site": SITE, "domain": dom, "start": DAY,
               "end": DAY, "targets": ["plant", "s0"], "max_horizon_s": 120, "step_s": 60,
               "table_horizons_s": [60, 120], "scatter_horizons_s": [0, 120],
               "issue_every_s": 120,
               "instruments": [{"label": "USI", "instrument": "cam", "camera": "truth",
                                "classes": "truth"},
                               {"label": "TSI", "instrument": "tsi", "camera": "nominal",
                                "classes": "truth"}]}
        p = folder / "exp.yaml"
        p.write_text(yaml.safe_dump(exp))
        return ["compare", str(p), "--out", str(folder / "out")]
    if verb == "reprocess":
        cfg = {"sites": [{"id": SITE}], "stages": ["detect", "report"]}
        p = folder / "nightly.yaml"
        p.write_text(yaml.safe_dump(cfg))
        return ["reprocess", "--archive", url, "--config", str(p), "--start", DAY, "--end",
                DAY]
    if verb == "stereo":
        return ["stereo-days", "--pair", str(Path(dom)), "--start", DAY, "--end", DAY,
                "--archive", url, "--workers", "1", "--json"]
    if verb == "twin":
        return ["twin", "generate", str(Path(dom)), "--start", DAY, "--out", url, "--engine",
                "local", "--json"]
    if verb == "siting":
        return ["siting", str(Path(dom)), "--out", url, "--population", "24", "--generations",
                "15", "--no-grid-check", "--json"]
    raise ValueError(verb)


def long_base(verb: str, folder: Path, forecast_base: Path | None = None,
              shared_data: Path | None = None) -> tuple[str, str, str]:
    """``(base_url, input, site)`` of a long verb: ``input`` is what :func:`command` passes as
    ``dom`` (the pair file, the scene, the siting config); ``base_url`` the archive the run
    reads (not copied: the run writes a new archive or folder)."""
    folder.mkdir(parents=True, exist_ok=True)
    if verb == "stereo":
        sys.path.insert(0, str(ROOT / "tests"))
        from stereo_pair_files import write_twin_archive

        info = write_twin_archive(str(folder / "pair-images.zarr"),
                                  times=tuple(f"{DAY}T18:{m:02d}:00Z" for m in range(30, 34)),
                                  pair_yaml=folder / "pair.yaml")
        return str(folder / "pair-images.zarr"), str(info["pair_path"]), info["site"]
    if verb == "twin":
        return "", str(Path(forecast_base) / "scene.yaml"), SITE
    if verb == "siting":
        cfg = yaml.safe_load((ROOT / "configs" / "siting" / "hope-melpitz.yaml").read_text())
        cfg["source"]["path"] = str(Path(shared_data) / "irradiance" / "hope-melpitz"
                                    / "hope_melpitz_1s.h5")  # the shipped config's file
        p = folder / "siting.yaml"
        p.write_text(yaml.safe_dump(cfg))
        return "", str(p), ""
    raise ValueError(verb)


def _prepare(verb: str, base_url: str, dom: str, url: str) -> None:
    """A copy of the stored archive with what ``verb`` reads (evaluate: a forecast); the long
    verbs write a new archive or folder (nothing to copy)."""
    if verb in LONG_VERBS:
        return
    shutil.copytree(base_url, url)
    if verb == "evaluate":
        _run(_forecast_args(url, dom))


def _run(args: list[str], env: dict | None = None, timeout: float = 600) -> tuple[int, float]:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "skycast.flows.cli", *args], cwd=ROOT,
                         env=env or ENV, capture_output=True, text=True, timeout=timeout)
    assert out.returncode in (0, 3), f"{args[0]}: exit {out.returncode}\n{out.stderr[-2000:]}"
    return out.returncode, time.perf_counter() - t0


def _kill(args: list[str], *, delay_s: float | None, env: dict) -> tuple[int, float]:
    """Run ``args``, SIGKILL it after ``delay_s`` (None: let it end); exit status (negative:
    the signal) and how long it ran."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "skycast.flows.cli", *args], cwd=ROOT,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc.wait(timeout=delay_s if delay_s is not None else 600)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    return proc.returncode, time.perf_counter() - t0


def _commits(url: str) -> int:
    from skycast.storage.archive import Archive

    if not Path(url).exists():
        return 0
    return sum(1 for _ in Archive(url, "r").repo.ancestry(branch="main"))


def _scrub_json(obj):
    if isinstance(obj, dict):
        return {k: _scrub_json(v) for k, v in obj.items() if k not in VOLATILE_KEYS}
    if isinstance(obj, list):
        return [_scrub_json(v) for v in obj]
    return obj


def _folder_digest(folder: str) -> dict:
    """sha256 of every file of an output folder (JSON with its wall-clock keys removed)."""
    import hashlib
    import json

    out = {}
    for f in sorted(Path(folder).rglob("*")):
        if f.is_file():
            data = f.read_bytes()
            if f.suffix == ".json":
                data = json.dumps(_scrub_json(json.loads(data)), sort_keys=True).encode()
            out[str(f.relative_to(folder))] = hashlib.sha256(data).hexdigest()
    return out


def _digest(url: str, verb: str = "detect", site: str = SITE) -> dict:
    from skycast.storage.archive import Archive
    from skycast.storage.nightly_state import content_digest

    if verb == "siting":
        return _folder_digest(url)
    return content_digest(Archive(url, "r"), site)


def kill_sweep(verb: str, base_url: str, dom: str, folder: Path, *, n: int, seed: int,
               modes: tuple[str, ...] = ("commit", "random"), site: str = SITE) -> list[dict]:
    """Kill ``verb`` ``n`` times (alternating modes); one record per kill."""
    if verb in NO_COMMIT_VERBS:
        modes = tuple(m for m in modes if m != "commit") or ("random",)
    folder.mkdir(parents=True, exist_ok=True)
    ref = str(folder / "ref.zarr")
    _prepare(verb, base_url, dom, ref)
    commits = (lambda u: 0) if verb in NO_COMMIT_VERBS else _commits
    c0 = commits(ref) if Path(ref).exists() else 1  # a new one: icechunk's first snapshot
    (folder / "ref").mkdir()
    rc_ref, duration = _run(command(verb, ref, dom, folder / "ref"))
    n_commits = max(1, commits(ref) - c0)
    want = _digest(ref, verb, site)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        mode = modes[k % len(modes)]
        url = str(folder / f"k{k}.zarr")
        work = folder / f"k{k}"
        rec = {"verb": verb, "mode": mode}
        if mode == "commit":
            _prepare(verb, base_url, dom, url)
            work.mkdir()
            env = dict(ENV)
            at = int(rng.integers(1, n_commits + 1))
            delay = rng.uniform(0.0, 0.05)
            env["SKYCAST_FAULT_COMMIT_ALARM"] = f"{at}:{delay:.4f}"
            rc, _ = _kill(command(verb, url, dom, work), delay_s=None, env=env)
            if rc >= 0:  # it ended before the timer: again, the signal inside the commit
                shutil.rmtree(url, ignore_errors=True)
                shutil.rmtree(work, ignore_errors=True)
                _prepare(verb, base_url, dom, url)
                work.mkdir()
                env["SKYCAST_FAULT_COMMIT_ALARM"] = f"{at}:0.000001"
                rc, _ = _kill(command(verb, url, dom, work), delay_s=None, env=env)
            rec.update(commit=at, of=n_commits, signal=-rc if rc < 0 else None)
        else:  # a real SIGKILL of the running process: a delay past its end is drawn again
            delay = float(rng.uniform(0.1, 0.9) * duration)
            tries = 0
            while tries < 3:
                tries += 1
                shutil.rmtree(url, ignore_errors=True)
                shutil.rmtree(work, ignore_errors=True)
                _prepare(verb, base_url, dom, url)
                work.mkdir()
                rc, ran = _kill(command(verb, url, dom, work), delay_s=delay, env=dict(ENV))
                if rc < 0:
                    break
                delay = float(rng.uniform(0.1, 0.9) * ran)  # within the run it just made
            rec.update(delay_s=round(delay, 2), tries=tries, signal=-rc if rc < 0 else None)
        rc2, _ = _run(command(verb, url, dom, work))
        got = _digest(url, verb, site)
        diff = sorted(k2 for k2 in set(want) | set(got) if want.get(k2) != got.get(k2))
        rec.update(rerun_exit=rc2, differing=diff[:5],
                   survived=rc2 == rc_ref and not diff)
        out.append(rec)
    return out


def test_detect_killed_inside_a_commit_reruns_to_the_same_product(forecast_twin, tmp_path):
    url, dom, _ = forecast_twin
    res = kill_sweep("detect", url, dom, tmp_path, n=1, seed=3, modes=("commit",))
    assert res[0]["signal"] == signal.SIGALRM, res  # it died inside (or just after) a commit
    assert all(r["survived"] for r in res), res


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("verb", KILL_VERBS)
def test_kill_sweep(verb, forecast_twin, tmp_path, capsys):
    url, dom, _ = forecast_twin
    res = kill_sweep(verb, url, dom, tmp_path, n=4, seed=7)
    with capsys.disabled():
        print(f"\nkill sweep {verb}: {res}")
    assert all(r["survived"] for r in res), res


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("verb", KILL_VERBS)
def test_random_kill_sweep(verb, forecast_twin, tmp_path, capsys):
    """Four real SIGKILLs of ``verb`` at random moments of its run (each while it runs: a delay
    past the end is drawn again), each rerun equal to an uninterrupted run; the count printed."""
    url, dom, _ = forecast_twin
    res = kill_sweep(verb, url, dom, tmp_path, n=4, seed=11, modes=("random",))
    ok = sum(r["survived"] for r in res)
    with capsys.disabled():
        print(f"\nrandom kill sweep {verb}: {ok} of {len(res)} kills survived, "
              f"{sum(r['signal'] == signal.SIGKILL for r in res)} SIGKILLs of a running "
              f"process: {res}")
    assert all(r["signal"] == signal.SIGKILL for r in res), res
    assert ok == len(res), res


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("verb", ["stereo", "twin"])
def test_long_run_killed_reruns_to_the_same_product(verb, forecast_twin, tmp_path, capsys):
    """``stereo-days`` and ``twin generate`` (the first stage of ``skycast demo``) killed once
    inside a commit and once at a random moment of the run: the rerun finishes and its
    product equals an uninterrupted run's."""
    url, _, folder = forecast_twin
    base, inp, site = long_base(verb, tmp_path / "in", forecast_base=Path(folder))
    res = kill_sweep(verb, base, inp, tmp_path / "sweep", n=2, seed=5, site=site)
    with capsys.disabled():
        print(f"\nkills {verb}: {res}")
    assert [r["mode"] for r in res] == ["commit", "random"]
    assert all(r["signal"] is not None for r in res), res  # every kill reached a live process
    assert all(r["survived"] for r in res), res


@pytest.mark.slow
@pytest.mark.data
@pytest.mark.timeout(3600)
def test_siting_killed_reruns_to_the_same_files(shared_data, tmp_path, capsys):
    """``skycast siting`` killed twice at random moments of its run: the rerun writes the same
    output folder (every CSV, figure and the page bit for bit, ``summary.json`` without its
    timings) as an uninterrupted run."""
    _, inp, _ = long_base("siting", tmp_path / "in", shared_data=shared_data)
    res = kill_sweep("siting", "", inp, tmp_path / "sweep", n=2, seed=5)
    with capsys.disabled():
        print(f"\nkills siting: {res}")
    assert all(r["mode"] == "random" and r["signal"] == signal.SIGKILL for r in res), res
    assert all(r["survived"] for r in res), res


def _main() -> None:  # pragma: no cover - the sweep command of docs/ARCHIVE.md
    import argparse
    import json
    import tempfile

    ap = argparse.ArgumentParser(description="SIGKILL-and-rerun sweep of the archive verbs")
    ap.add_argument("--kills", type=int, default=4, help="kills per verb (alternating a "
                    "commit-timer kill and a random-moment kill)")
    ap.add_argument("--verbs", default=",".join(KILL_VERBS), help="comma-separated, of "
                    f"{', '.join(KILL_VERBS + LONG_VERBS)}")
    ap.add_argument("--data", help="the shared data folder (siting)",
                    default=os.environ.get("SKYCAST_SHARED_DATA", str(ROOT.parent / "shared"
                                                                        / "data")))
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--modes", default="commit,random", help="kill modes, alternated: commit "
                    "(a timer inside the k-th commit), random (SIGKILL at a random moment); "
                    "'random' alone for a random-moment sweep")
    ap.add_argument("--base", help="folder of an already built forecast twin (a.zarr, "
                    "domain.yaml); default: build one")
    ns = ap.parse_args()
    modes = tuple(m.strip() for m in ns.modes.split(",") if m.strip())
    import skycast.storage.archive  # noqa: F401 - the package before tests/ (its skycast/)

    sys.path.insert(0, str(ROOT / "tests"))
    root = Path(tempfile.mkdtemp(prefix="verb-kills-"))
    if ns.base:
        url, dom = str(Path(ns.base) / "a.zarr"), str(Path(ns.base) / "domain.yaml")
    else:
        from forecast_twin import build_forecast_twin

        (root / "base").mkdir()
        url, dom, _ = build_forecast_twin(root / "base")
    recs = []
    for verb in ns.verbs.split(","):
        t0 = time.perf_counter()
        if verb in LONG_VERBS:
            base, inp, site = long_base(verb, root / f"in-{verb}",
                                        forecast_base=Path(url).parent,
                                        shared_data=Path(ns.data))
            res = kill_sweep(verb, base, inp, root / verb, n=ns.kills, seed=ns.seed, site=site,
                             modes=modes)
        else:
            res = kill_sweep(verb, url, dom, root / verb, n=ns.kills, seed=ns.seed, modes=modes)
        for r in res:
            print(json.dumps(r), flush=True)
        ok = sum(r["survived"] for r in res)
        print(f"{verb}: {ok} of {len(res)} kills survived "
              f"({sum(r['mode'] == 'commit' for r in res)} inside a commit, "
              f"{sum(r['signal'] is not None for r in res)} killed before the end, "
              f"{sum(r.get('tries', 1) - 1 for r in res)} delays drawn again; "
              f"{time.perf_counter() - t0:.0f} s)", flush=True)
        recs += res
        shutil.rmtree(root / verb, ignore_errors=True)
    print(f"{sum(r['survived'] for r in recs)} of {len(recs)} kills survived over "
          f"{len(ns.verbs.split(','))} verbs (rerun equal to an uninterrupted run)")
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    _main()
