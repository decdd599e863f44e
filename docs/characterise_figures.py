"""Print the measured figures of docs/CHARACTERISATION.md ("The twin as the test bench").

    python docs/characterise_figures.py [--twin] [--wahrsis] [--work DIR]

``--twin`` (default when neither is named) writes the small twin lab of
``tests/tasks/test_characterise_twin.py`` (``configs/twin/characterise.yaml`` at 160 x 160 px,
51 hot pixels, fewer repeats: the ``twin_lab`` fixture of ``tests/conftest.py``), characterises
it (:func:`skycast.tasks.characterise.characterise_lab`) and prints each measured figure beside
the planted one (``truth.json``), then ingests the lab's sky captures without and with the
references (:func:`skycast.tasks.characterise_demo.compare_ingest`) and prints the errors against
the true radiance. A few minutes on two cores.

``--wahrsis`` runs :func:`skycast.characterise.jpeg.compare_jpeg_response` on the WAHRSIS 3 and 4
brackets of ``../shared/data/wahrsis-stereo`` (or ``$SKYCAST_SHARED_DATA``) as
``tests/skycast/characterise/test_jpeg_wahrsis.py`` does, and prints the agreement.
Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "skycast" / "characterise"))
DATA = Path(os.environ.get("SKYCAST_SHARED_DATA", ROOT.parent / "shared" / "data"))


def _r(x, d=4):
    if isinstance(x, list | tuple):
        return [_r(v, d) for v in x]
    return None if x is None or not np.isfinite(x) else round(float(x), d)


def twin_lab(work: Path) -> Path:
    """The lab of the tests' ``twin_lab`` fixture (same edits of the scene)."""
    import yaml

    from skycast.tasks.twin_lab import generate_lab

    cfg = yaml.safe_load((ROOT / "configs" / "twin" / "characterise.yaml").read_text())
    cfg["camera"]["image_size"] = [160, 160]
    cfg["sensor"]["hot_pixel_fraction"] = 0.002
    cfg["dark"]["exposure_times_ms"] = cfg["dark"]["exposure_times_ms"][::2]
    for k, n in (("dark", 5), ("flat", 5), ("linearity", 3), ("hdr", 5), ("stray", 1),
                 ("colour", 1)):
        cfg[k]["repeats"] = n
    cfg["sky"]["times_utc"] = cfg["sky"]["times_utc"][:2]
    scene = work / "scene.yaml"
    scene.write_text(yaml.safe_dump(cfg))
    generate_lab(str(scene), str(work / "lab"))
    return work / "lab"


def twin(work: Path) -> dict:
    from skycast.tasks.characterise import LabOptions, characterise_lab
    from skycast.tasks.characterise_demo import compare_ingest

    lab = twin_lab(work)
    run = characterise_lab(lab, LabOptions(bayer="RGGB", ad_halves=True))
    r = run.results
    truth = json.loads((lab / "truth.json").read_text())
    hot = np.load(lab / "truth" / "hot.npy")
    det = run.objects["dark"].hot
    rows = {}
    for key, tkey in (("gain_e_per_count", "gain_e_per_count"),
                      ("read_noise_counts", "read_noise_counts"),
                      ("prnu_percent", "prnu_percent"),
                      ("linear_window_counts", "linear_window_counts"),
                      ("stray_light_mean_fraction", "stray_light_mean_fraction"),
                      ("dark_current_counts_per_s", "dark_current_counts_per_s"),
                      ("dynamic_range_db", "dynamic_range_db"),
                      ("bias_counts", "bias_counts"), ("full_well_e", "saturation_e")):
        rows[key] = {"measured": _r(r.get(key)), "planted": _r(truth.get(tkey))}
    rows["hot_pixels"] = {"found": int((det & hot).sum()), "planted": int(hot.sum()),
                          "false": int((det & ~hot).sum())}
    rows["hdr_noise_over_model_median"] = _r(r["hdr_noise"]["hdr_noise_over_model_median"], 3)
    ing = compare_ingest(lab, run, str(work / "without.zarr"), str(work / "with.zarr"))
    keys = ("median_abs_rel_error", "rbr_median_abs_rel_error")
    rows["ingest_vs_true_radiance"] = {
        side: {**{k: _r(ing[side][k]) for k in keys},
               "smooth": {k: _r(ing[side]["smooth"][k]) for k in keys}}
        for side in ("without", "with")}
    return rows


def wahrsis() -> dict:
    from test_jpeg_wahrsis import wahrsis_response

    out = {}
    for camera in ("wahrsis3", "wahrsis4"):
        res = wahrsis_response(DATA, ROOT / "configs", camera)
        out[camera] = {k: _r(res[k], 3) for k in (
            "response_rms_ln", "exposure_ratio_recorded", "exposure_ratio_linearity",
            "exposure_ratio_debevec_malik", "ratio_curve_max_deviation")}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--twin", action="store_true")
    ap.add_argument("--wahrsis", action="store_true")
    ap.add_argument("--work", help="folder for the lab and archives (default: a temporary one)")
    args = ap.parse_args(argv)
    do_twin = args.twin or not args.wahrsis
    out: dict = {}
    if args.wahrsis:
        if not (DATA / "wahrsis-stereo").is_dir():
            print(f"error: {DATA / 'wahrsis-stereo'}: real data folder not present (set "
                  "SKYCAST_SHARED_DATA)", file=sys.stderr)
            return 1
        out["wahrsis"] = wahrsis()
    if do_twin:
        if args.work:
            Path(args.work).mkdir(parents=True, exist_ok=True)
            out["twin"] = twin(Path(args.work))
        else:
            with tempfile.TemporaryDirectory(prefix="skycast-char-") as d:
                out["twin"] = twin(Path(d))
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
