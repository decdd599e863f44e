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
content_digest`). The default suite kills ``detect`` once inside a commit; the slow suite sweeps
every verb. ``python tests/flows/verb_corpus.py --kills N`` prints the sweep in the corpus
summary.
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
                "--engine", "local", "--targets", "s0,s1,plant"]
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
    raise ValueError(verb)


def _prepare(verb: str, base_url: str, dom: str, url: str) -> None:
    """A copy of the stored archive with what ``verb`` reads (evaluate: a forecast)."""
    shutil.copytree(base_url, url)
    if verb == "evaluate":
        _run(_forecast_args(url, dom))


def _run(args: list[str], env: dict | None = None, timeout: float = 600) -> tuple[int, float]:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "skycast.flows.cli", *args], cwd=ROOT,
                         env=env or ENV, capture_output=True, text=True, timeout=timeout)
    assert out.returncode in (0, 3), f"{args[0]}: exit {out.returncode}\n{out.stderr[-2000:]}"
    return out.returncode, time.perf_counter() - t0


def _kill(args: list[str], *, delay_s: float | None, env: dict) -> int:
    proc = subprocess.Popen([sys.executable, "-m", "skycast.flows.cli", *args], cwd=ROOT,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc.wait(timeout=delay_s if delay_s is not None else 600)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    return proc.returncode


def _commits(url: str) -> int:
    from skycast.storage.archive import Archive

    return sum(1 for _ in Archive(url, "r").repo.ancestry(branch="main"))


def _digest(url: str) -> dict:
    from skycast.storage.archive import Archive
    from skycast.storage.nightly_state import content_digest

    return content_digest(Archive(url, "r"), SITE)


def kill_sweep(verb: str, base_url: str, dom: str, folder: Path, *, n: int, seed: int,
               modes: tuple[str, ...] = ("commit", "random")) -> list[dict]:
    """Kill ``verb`` ``n`` times (alternating modes); one record per kill."""
    folder.mkdir(parents=True, exist_ok=True)
    ref = str(folder / "ref.zarr")
    _prepare(verb, base_url, dom, ref)
    c0 = _commits(ref)
    (folder / "ref").mkdir()
    rc_ref, duration = _run(command(verb, ref, dom, folder / "ref"))
    n_commits = max(1, _commits(ref) - c0)
    want = _digest(ref)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        mode = modes[k % len(modes)]
        url = str(folder / f"k{k}.zarr")
        _prepare(verb, base_url, dom, url)
        work = folder / f"k{k}"
        work.mkdir()
        env = dict(ENV)
        rec = {"verb": verb, "mode": mode}
        if mode == "commit":
            at = int(rng.integers(1, n_commits + 1))
            env["SKYCAST_FAULT_COMMIT_ALARM"] = f"{at}:{rng.uniform(0.0, 0.05):.4f}"
            rc = _kill(command(verb, url, dom, work), delay_s=None, env=env)
            rec.update(commit=at, of=n_commits, signal=-rc if rc < 0 else None)
        else:
            delay = float(rng.uniform(0.0, duration))
            rc = _kill(command(verb, url, dom, work), delay_s=delay, env=env)
            rec.update(delay_s=round(delay, 2), signal=-rc if rc < 0 else None)
        rc2, _ = _run(command(verb, url, dom, work))
        got = _digest(url)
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
