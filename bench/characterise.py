"""Benchmark: full characterisation of a 250-frame dark series and a 250-frame flat series.

The series are the seed's (section 2.5.2: 25 integration times from 1 ms to 2 s, ten repeats)
at the KAI-04022's 2048 x 2048 pixels, 12 bits, written as a lab writes them (lab-folder
contract, one 16-bit file per frame) by the twin's sensor model (gain 0.174 counts/e-, read
noise 3.6 counts, bias with column pattern and two A/D halves, dark current 25 e-/s, 0.1 % hot
pixels, 1 % PRNU, the characterisation scene's nonlinearity), then characterised exactly as
``skycast characterise dark`` and ``skycast characterise ptc --dark`` do: streaming, one level
at a time, frames decoded on a read-ahead thread while numba folds the previous one in.

Prints JSON: seconds for the dark and the flat analysis (and their sum, the figure the target
of at most 2 minutes on 2 cores applies to), frames per second, the peak resident memory
(psutil, sampled every 20 ms; and tracemalloc's peak of traced allocations with
``--tracemalloc``) against the size of one whole series in memory, the measured figures
against the planted ones, and the machine's load average (timings are wall clock: other work
on the cores slows them). Generating the frames is timed separately and not part of the target.
Measures, fails nothing. ``--quick``: 512 x 512, 13 times x 4 repeats.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

DARK_MS = [1, 1.37, 1.88, 2.58, 3.54, 4.86, 6.66, 9.14, 12.5, 17.2, 23.6, 32.3, 44.4, 60.9,
           83.5, 115, 157, 216, 296, 406, 557, 764, 1048, 1438, 2000]
FLAT_MS = [0.05, 0.3, 0.39, 0.51, 0.66, 0.85, 1.1, 1.43, 1.86, 2.42, 3.14, 4.08, 5.3, 6.88,
           8.93, 11.6, 15.1, 19.6, 25.4, 33.0, 42.9, 55.7, 72.3, 93.9, 122]


class PeakRSS:
    """Sample this process's resident memory every ``dt`` seconds on a thread; keep the max."""

    def __init__(self, dt: float = 0.02):
        import psutil

        self.proc = psutil.Process()
        self.dt = dt
        self.peak = self.proc.memory_info().rss
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self.proc.memory_info().rss)
            time.sleep(self.dt)

    def __enter__(self):
        self.start = self.proc.memory_info().rss
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()


def generate(out: Path, size: int, dark_ms, flat_ms, repeats: int, ext: str) -> dict:
    """Write the dark and flat series with the twin's sensor model; returns truth figures."""
    import yaml

    from skycast.storage.lab_frames import write_lab_frame
    from skycast.twin.lab import lab_context, parse_lab_scene

    cfg = yaml.safe_load((ROOT / "configs" / "twin" / "characterise.yaml").read_text())
    cfg["camera"]["image_size"] = [size, size]
    for k in ("linearity", "hdr", "stray", "colour", "sky"):
        cfg.pop(k, None)
    ctx = lab_context(parse_lab_scene(cfg))
    m = ctx.model
    rng = np.random.default_rng(1)
    zero = np.zeros(m.shape, np.float32)
    for ms in dark_ms:
        for r in range(repeats):
            write_lab_frame(out / "dark", ms, r, m.expose(zero, ms / 1e3, rng=rng), ext=ext)
    rgb = np.ones(m.shape + (3,), np.float32) * np.asarray([42.5, 50.0, 37.5], np.float32)
    rate = m.photo_rate(rgb)
    for ms in flat_ms:
        for r in range(repeats):
            write_lab_frame(out / "flat", ms, r, m.expose(rate, ms / 1e3, rng=rng), ext=ext)
    g = m.spec.gain_counts_per_e * float(np.mean(m.half_gain))
    return {"gain_e_per_count": 1 / g, "read_noise_counts": m.spec.read_noise_counts,
            "hot_pixels": int(m.hot.sum()),
            "prnu_percent": float(100 * np.std(m.prnu[~m.hot]) / np.mean(m.prnu[~m.hot]))}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="512 x 512, 13 times x 4 repeats")
    ap.add_argument("--size", type=int, default=None, help="frame size [px] (default 2048)")
    ap.add_argument("--ext", default="tif", choices=["tif", "png"],
                    help="frame format (TIFF decodes fastest; PNG is also in the contract)")
    ap.add_argument("--keep", type=Path, default=None,
                    help="folder to keep (or reuse) the generated series")
    ap.add_argument("--tracemalloc", action="store_true", help="also trace allocations")
    args = ap.parse_args(argv)
    size = args.size or (512 if args.quick else 2048)
    dark_ms = DARK_MS[::2] if args.quick else DARK_MS
    flat_ms = FLAT_MS[::2] if args.quick else FLAT_MS
    reps = 4 if args.quick else 10
    work = args.keep or Path(tempfile.mkdtemp(prefix="skycast-bench-char-"))
    t0 = time.perf_counter()
    marker = work / "truth.json"
    if marker.is_file():
        truth = json.loads(marker.read_text())
        gen_s = 0.0
    else:
        truth = generate(work, size, dark_ms, flat_ms, reps, args.ext)
        marker.write_text(json.dumps(truth))
        gen_s = time.perf_counter() - t0
    from skycast.tasks.characterise import LabOptions, dark_from_dir, flats_from_dir

    opts = LabOptions(bayer="RGGB", ad_halves=True)
    if args.tracemalloc:
        import tracemalloc

        tracemalloc.start()
    load0 = os.getloadavg()
    with PeakRSS() as mem:
        t1 = time.perf_counter()
        dark = dark_from_dir(work / "dark", opts)
        t2 = time.perf_counter()
        flat = flats_from_dir(work / "flat", opts, dark)
        t3 = time.perf_counter()
    traced = None
    if args.tracemalloc:
        import tracemalloc

        traced = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    n_dark = len(dark_ms) * reps
    n_flat = len(flat_ms) * reps
    ds, fs = dark.summary(), flat.summary()
    out = {
        "frames": {"dark": n_dark, "flat": n_flat}, "size_px": [size, size], "bits": 12,
        "format": args.ext, "generate_s": round(gen_s, 1),
        "dark_s": round(t2 - t1, 1), "flat_s": round(t3 - t2, 1),
        "characterise_s": round(t3 - t1, 1),
        "frames_per_s": round((n_dark + n_flat) / (t3 - t1), 2),
        "target_s": 120, "cores": os.cpu_count(),
        "peak_rss_mb": round(mem.peak / 2**20), "rss_before_mb": round(mem.start / 2**20),
        "traced_peak_mb": round(traced / 2**20) if traced else None,
        "one_series_in_memory_mb": round(n_dark * size * size * 2 / 2**20),
        "measured": {"gain_e_per_count": fs["gain_e_per_count"],
                     "read_noise_counts": ds["read_noise_counts"],
                     "hot_pixels": ds["hot_pixels"], "prnu_percent": fs["prnu_percent"],
                     "linear_window_counts": fs.get("linear_window_counts")},
        "planted": truth,
        "load_average_1min": [round(load0[0], 2), round(os.getloadavg()[0], 2)],
    }
    print(json.dumps(out))
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return out


if __name__ == "__main__":
    main()
