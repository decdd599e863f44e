"""The adaptive method: Otsu against OpenCV, camera and image thresholds, sun pixels classed,
the auto rule, folder references; and its accuracy on real SWIMSEG patches (Dev, Lee and
Winkler 2017, CC BY-NC 4.0, read in place)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from skycast.detect import CLEAR, NOT_SKY, THICK, THIN
from skycast.detect.adaptive import (
    camera_reference,
    detect_adaptive,
    image_threshold,
    otsu_threshold,
)
from skycast.detect.interface import auto_method, detect, folder_options, get_method
from skycast.detect.transfer import confusion4, summary, swimcat_truth


def test_otsu_matches_opencv():
    rng = np.random.default_rng(3)
    v = np.concatenate([rng.normal(0.3, 0.04, 6000), rng.normal(0.02, 0.05, 4000)])
    t, eta = otsu_threshold(v, bins=256, value_range=(-0.3, 0.6))
    # OpenCV's Otsu on the same 256 levels
    codes = np.clip(np.round((np.clip(v, -0.3, 0.6) + 0.3) / 0.9 * 255), 0, 255).astype(np.uint8)
    t_cv, _ = cv2.threshold(codes.reshape(1, -1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    t_cv = t_cv / 255 * 0.9 - 0.3
    assert abs(t - t_cv) < 2 * 0.9 / 256  # within two histogram bins
    assert 0.1 < t < 0.22 and eta > 0.8


def test_unimodal_image_keeps_the_camera_threshold():
    rng = np.random.default_rng(4)
    clear_gradient = np.linspace(0.18, 0.40, 20000) + rng.normal(0, 0.01, 20000)
    t, eta, bimodal = image_threshold(clear_gradient, 0.15)
    assert not bimodal and t == 0.15 and eta < 0.8
    # a bimodal histogram takes its own threshold
    v = np.concatenate([rng.normal(0.3, 0.03, 5000), rng.normal(0.0, 0.03, 5000)])
    t, _, bimodal = image_threshold(v, 0.25)
    assert bimodal and 0.1 < t < 0.2


def test_small_outlying_cluster_is_not_a_second_mode():
    """The over-exposed WAHRSIS frame's case: sky and cloud in one compressed mode near 0, a
    2 % cluster of blue lens-rim fringe at 0.6. Otsu splits the cluster off (threshold far
    above the sky: everything cloud); the class-size test keeps the camera's threshold."""
    rng = np.random.default_rng(6)
    v = np.concatenate([rng.normal(0.01, 0.05, 9800), np.full(200, 0.6)])
    t_otsu, _ = otsu_threshold(v)
    assert t_otsu > 0.2 and (v < t_otsu).mean() > 0.97  # what the test guards against
    t, _, bimodal = image_threshold(v, 0.03, max_dip=1.0)
    assert not bimodal and t == 0.03
    t, _, bimodal = image_threshold(v, 0.03, max_dip=1.0, min_class_fraction=0.0)
    assert bimodal and t == pytest.approx(t_otsu)


def test_mode_gap_keeps_one_cloud_patch_whole():
    """Two shades of one thick cloud (a SWIMCAT-like single-category patch: modes 0.00 and
    0.08) pass Otsu's separability and the valley test, but their means are closer than
    clear sky and cloud (0.25 apart): with a mode gap of 0.1 the camera threshold stands."""
    from skycast.detect.adaptive import split_stats

    rng = np.random.default_rng(7)
    one_cloud = np.concatenate([rng.normal(0.0, 0.006, 5000), rng.normal(0.08, 0.006, 5000)])
    t, _, bimodal = image_threshold(one_cloud, 0.2, min_mode_gap=0.0)
    assert bimodal and 0.0 < t < 0.08  # split inside the cloud: half of it "clear"
    side, gap = split_stats(one_cloud, t)
    assert side == pytest.approx(0.5, abs=0.02) and gap == pytest.approx(0.08, abs=0.01)
    t, _, bimodal = image_threshold(one_cloud, 0.2, min_mode_gap=0.1)
    assert not bimodal and t == 0.2
    sky_cloud = np.concatenate([rng.normal(0.3, 0.03, 5000), rng.normal(0.05, 0.03, 5000)])
    t, _, bimodal = image_threshold(sky_cloud, 0.2, min_mode_gap=0.1)
    assert bimodal and 0.1 < t < 0.25


def test_camera_reference_from_pooled_images_and_bounds():
    rng = np.random.default_rng(5)
    # a camera whose clear sky is redder than the default's: clear 0.16, cloud -0.02
    imgs = [np.concatenate([rng.normal(0.16, 0.03, int(3000 * f)),
                            rng.normal(-0.02, 0.03, int(3000 * (1 - f)))])
            for f in (1.0, 0.9, 0.5, 0.2, 0.0)]
    ref = camera_reference(imgs, default=0.20, max_camera_shift=0.15)
    assert ref.images == 5 and 0.04 < ref.threshold < 0.12
    assert camera_reference(imgs, default=0.20, max_camera_shift=0.05).threshold == \
        pytest.approx(0.15)
    assert camera_reference(imgs[:2], default=0.2).threshold == 0.2  # too few images


def _frame(h=120, w=160):
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.full((h, w, 3), 2, np.uint8)
    inside = (xx - w / 2) ** 2 + (yy - h / 2) ** 2 <= (0.45 * h) ** 2
    img[inside] = (92, 130, 170)                 # clear: (B-R)/(B+R) = 0.30
    cloud = inside & (xx < w / 2 - 10)
    img[cloud] = (205, 208, 212)                 # white cloud: 0.017
    veil = inside & (xx > w / 2 + 20)
    img[veil] = (150, 170, 200)                  # veil: 0.14
    sun = inside & ((xx - w / 2 - 5) ** 2 + (yy - h / 2) ** 2 < 25)
    img[sun] = 255
    return img, inside, cloud, veil, sun


def test_classes_sun_and_not_sky():
    img, inside, cloud, veil, sun = _frame()
    # the camera's threshold 0.2, clear at 0.3: thick more than one span (0.1) below, < 0.1
    cls, info = detect_adaptive(img, sky=inside, sun_mask=sun, reference=0.2,
                                min_separability=9.0, thick_depth=1.0, return_info=True)
    assert info["threshold"] == 0.2 and info["thick_threshold"] == pytest.approx(0.1, abs=0.01)
    assert (cls[~inside] == NOT_SKY).all()
    assert (cls[sun] == CLEAR).all()  # the sun's pixels get a class, not 255
    assert (cls[cloud] == THICK).mean() > 0.99
    assert (cls[veil & ~sun] == THIN).mean() > 0.99
    assert (cls[inside & ~cloud & ~veil & ~sun] == CLEAR).mean() > 0.99
    # on its own histogram (three modes) the image keeps clear sky clear and cloud cloud
    own = detect_adaptive(img, sky=inside, sun_mask=sun)
    assert (own[cloud] > 0).all() and (own[inside & ~cloud & ~veil & ~sun] == CLEAR).all()


def test_dark_cloud_is_thick():
    """A grey cumulus base whose ratio a desaturated camera leaves near the threshold (thin
    by the ratio rule) but darker than the clear sky is thick with the brightness rule; a
    bright veil at the same ratio stays thin (thin cloud adds light, only thick cloud can be
    darker than the sky behind it; adaptive module docstring, step 3)."""
    h, w = 60, 90
    img = np.zeros((h, w, 3), np.uint8)
    img[:, :30] = (92, 130, 170)      # clear: 0.30, brightness 131
    img[:, 30:60] = (80, 88, 105)     # dark base: 0.135, brightness 91
    img[:, 60:] = (160, 180, 210)     # bright veil: 0.135, brightness 183
    kw = dict(reference=0.2, min_separability=9.0, thick_depth=1.0)
    off = detect_adaptive(img, dark_ratio=0.0, **kw)
    on = detect_adaptive(img, dark_ratio=1.0, **kw)
    assert (off[:, 30:] == THIN).all() and (off[:, :30] == CLEAR).all()
    assert (on[:, 30:60] == THICK).all() and (on[:, 60:] == THIN).all()
    assert (on[:, :30] == CLEAR).all()


def test_rule_keywords_reach_the_rule_and_others_are_refused():
    """detect_adaptive passes its per-image rule (IMAGE_RULE) to classify_ratio unchanged: the
    same classes as classify_ratio on the same ratio image; a keyword outside the rule (a
    folder option, a typo) is a TypeError naming it."""
    from skycast.detect.adaptive import IMAGE_RULE, classify_ratio
    from skycast.detect.features import nrbr

    img, inside, _, _, sun = _frame()
    rule = {"min_separability": 9.0, "thick_depth": 0.5, "dark_ratio": 0.0}
    assert set(rule) <= set(IMAGE_RULE)
    got = detect_adaptive(img, sky=inside, sun_mask=sun, reference=0.2, **rule)
    lam = nrbr(img, encoding="display")
    want, _ = classify_ratio(lam, np.isfinite(lam) & inside, sun, 0.2, **rule)
    assert np.array_equal(got, want)
    with pytest.raises(TypeError, match="thick_dept"):
        detect_adaptive(img, thick_dept=1.0)


def test_folder_options_pass_through_classify_folder():
    """The camera reference's own options (max_camera_shift, min_images) reach the folder
    pass and are not handed to the per-image classifier."""
    from skycast.detect.transfer import classify_folder

    img, inside, *_ = _frame()
    a = classify_folder([img] * 3, "adaptive", options={"max_camera_shift": 0.0})
    b = classify_folder([img] * 3, "adaptive", options={"min_images": 99})
    assert all(x.shape == img.shape[:2] for x in a + b)


def test_auto_rule_and_registry():
    assert auto_method(encoding="display") == "adaptive"
    assert auto_method(encoding="linear", geometry=object(), library=None) == "adaptive"
    assert auto_method(encoding="linear", geometry=object(), library=object()) == "csl"
    img, inside, *_ = _frame()
    a = detect(img, "auto", sky=inside)
    b = get_method("adaptive")(img, sky=inside)
    assert (a == b).all()


def test_folder_options_one_reference_per_image_size():
    img, inside, *_ = _frame()
    big = cv2.resize(img, (320, 240), interpolation=cv2.INTER_NEAREST)
    big_sky = cv2.resize(inside.astype(np.uint8), (320, 240),
                         interpolation=cv2.INTER_NEAREST).astype(bool)
    opts = folder_options("auto", [img] * 3 + [big], [inside] * 3 + [big_sky])
    assert opts[0]["reference"] is opts[1]["reference"]
    assert opts[3]["reference"] is not opts[0]["reference"]
    assert opts[0]["reference"].images == 3 and opts[3]["reference"].images == 1
    assert folder_options("hyta", [img], [inside]) == [{}]


def test_confusion_counts_255_on_labelled_pixels_as_error():
    truth = np.array([[0, 0, 2, 255]], np.uint8)
    pred = np.array([[0, 255, 1, 2]], np.uint8)
    s = summary(confusion4(truth, pred))
    assert s["pixels"] == 3 and s["pixel_accuracy"] == pytest.approx(2 / 3)
    assert s["not_sky_given"] == pytest.approx(1 / 3) and s["thick_called_thin"] == 1.0
    assert (swimcat_truth("E-veil", (2, 2)) == THIN).all()
    assert (swimcat_truth("B-pattern", (2, 2)) == NOT_SKY).all()


@pytest.mark.data
def test_swimseg_adaptive_beats_fixed_and_hyta(shared_data):
    """On every other SWIMSEG capture day (40 patches), adaptive with the folder's camera
    reference is at least as accurate as hyta and the fixed R/B = 0.6 threshold."""
    from skycast.detect.transfer import classify_folder
    from skycast.storage.labels import read_swimseg

    items = read_swimseg(shared_data / "cloud-labels" / "swimseg")
    days = sorted({it.day for it in items})[1::2]
    items = [it for it in items if it.day in days][:40]
    imgs = [it.image[::2, ::2] for it in items]
    acc = {}
    for m in ("adaptive", "hyta", "rbr"):
        c = sum(confusion4(np.where(it.mask[::2, ::2] == 1, 3, 0).astype(np.uint8), k)
                for it, k in zip(items, classify_folder(imgs, m), strict=True))
        acc[m] = summary(c)["pixel_accuracy"]
    assert acc["adaptive"] >= acc["hyta"] - 0.005 and acc["adaptive"] > acc["rbr"], acc
    assert acc["adaptive"] > 0.88, acc


@pytest.mark.data
def test_swimcat_patches_of_one_category_are_not_split(shared_data):
    """SWIMCAT (Dev, Lee and Winkler 2015, CC BY-NC 4.0, read in place): 125 px patches, each
    of one category, most with a unimodal ratio histogram. The shipped adaptive rule must not
    split them at their own threshold (the held-out failure of a per-image split: 0.58 where
    one fixed threshold scores 0.99, docs/DETECT.md "Across cameras"): binary accuracy within
    0.005 of the fixed 0.18 on the scored categories, the image's own threshold used on at
    most 2 % of the clear and thick-dark patches; and thickness follows the categories (veil
    mostly thin, thick-dark nearly all thick, thick-white mostly thick: measured thin shares
    of the cloud 0.63 / 0.00 / 0.20, asserted within 0.05-0.1 of them)."""
    from skycast.detect.features import nrbr
    from skycast.detect.transfer import classify_folder, folder_region
    from skycast.storage.labels import read_swimcat

    items = read_swimcat(shared_data / "cloud-labels" / "swimcat")
    imgs = [it.image for it in items]
    regs = [folder_region(im) for im in imgs]
    cls = classify_folder(imgs, "adaptive", regions=regs)
    conf = {"adaptive": np.zeros((4, 4), np.int64), "fixed": np.zeros((4, 4), np.int64)}
    shares: dict[str, np.ndarray] = {}
    for it, r, k in zip(items, regs, cls, strict=True):
        truth = swimcat_truth(it.label, it.image.shape[:2])
        fixed = np.where(r.sky, np.where(nrbr(it.image) < 0.18, THICK, CLEAR), NOT_SKY)
        fixed[r.sun & r.sky] = CLEAR
        conf["adaptive"] += confusion4(truth, k)
        conf["fixed"] += confusion4(truth, fixed.astype(np.uint8))
        v = k[r.sky]
        shares.setdefault(it.label, np.zeros(3))
        shares[it.label] += [np.count_nonzero(v == c) for c in (CLEAR, THIN, THICK)]
    acc = {m: summary(c)["pixel_accuracy"] for m, c in conf.items()}
    assert acc["adaptive"] >= acc["fixed"] - 0.005, acc
    split = []
    ref = folder_options("adaptive", imgs, [r.sky & ~r.sun for r in regs])
    for it, r, o in zip(items, regs, ref, strict=True):
        if it.label in ("A-sky", "C-thick-dark"):
            _, info = detect_adaptive(it.image, sky=r.sky, sun_mask=r.sun, return_info=True,
                                      **o)
            split.append(info["bimodal"])
    assert np.mean(split) <= 0.02, np.mean(split)
    frac = {lab: s / s.sum() for lab, s in shares.items()}
    cloud = {lab: f[1:].sum() for lab, f in frac.items()}
    thin_of_cloud = {lab: frac[lab][1] / max(cloud[lab], 1e-9) for lab in frac}
    assert thin_of_cloud["E-veil"] > 0.55, thin_of_cloud
    assert thin_of_cloud["C-thick-dark"] < 0.05, thin_of_cloud
    assert thin_of_cloud["D-thick-white"] < 0.3, thin_of_cloud


def test_camera_threshold_follows_the_clear_level_not_the_folder_mix():
    """The camera threshold is min(default, 0.6 x the camera's clear level) (adaptive module
    docstring, step 1): a camera as blue as the default's keeps the default whether its folder
    is mostly clear or mostly cloudy (the former rule, the pooled split itself, gave 0.21 on
    SWIMSEG and 0.15 on SWIMCAT, one camera), a paler one gets 0.6 of its clear level."""
    rng = np.random.default_rng(7)

    def folder(clear, cloud, fractions):
        return [np.concatenate([rng.normal(clear, 0.03, int(4000 * f)),
                                rng.normal(cloud, 0.03, int(4000 * (1 - f)))])
                for f in fractions]

    mostly_clear = folder(0.33, 0.0, (1.0, 0.9, 0.8, 0.7, 0.5))
    mostly_cloud = folder(0.33, 0.0, (0.4, 0.2, 0.1, 0.0, 0.0, 0.3))
    a, b = camera_reference(mostly_clear), camera_reference(mostly_cloud)
    assert a.threshold == pytest.approx(0.18) and b.threshold == pytest.approx(0.18)
    # the former rule (the pooled split itself) moves even this camera off the default
    for f in (mostly_clear, mostly_cloud):
        assert camera_reference(f, clear_fraction=0.0).threshold < 0.15
    # a folder of clear days only: the pooled split falls inside the clear sky; the former
    # rule raises the threshold into it, the clear-level rule never raises it
    clear_days = [rng.normal(0.25, 0.06, 4000) + 0.1 * rng.random(4000) for _ in range(5)]
    assert camera_reference(clear_days).threshold == pytest.approx(0.18)
    assert camera_reference(clear_days, clear_fraction=0.0).threshold > 0.2
    pale = camera_reference(folder(0.09, -0.01, (0.9, 0.6, 0.4, 0.2)))
    assert pale.threshold == pytest.approx(0.6 * 0.09, abs=0.01)
    assert pale.clear_level == pytest.approx(0.09, abs=0.01)


@pytest.mark.data
def test_camera_threshold_on_real_cameras(shared_data):
    """Real folders (SWIMSEG / SWIMCAT patches, Dev, Lee and Winkler, CC BY-NC 4.0; the WAHRSIS
    brackets, Savoy et al., BSD-3-Clause; read in place): SWIMSEG's and SWIMCAT's patches come
    from one camera and get one threshold, the fixed 0.18 (measured 0.180 / 0.179, the former
    pooled rule 0.214 / 0.148); the paler WAHRSIS cameras get a lower one (measured 0.058 /
    0.047 at full resolution; here every 4th pixel)."""
    from skycast.detect.transfer import folder_region
    from skycast.storage.folder_images import read_rgb8
    from skycast.storage.labels import read_swimcat, read_swimseg

    def ref(images):
        regs = [folder_region(im) for im in images]
        return folder_options("adaptive", images, [r.sky & ~r.sun for r in regs])[0][
            "reference"].threshold

    seg = [it.image[::4, ::4] for it in read_swimseg(shared_data / "cloud-labels" / "swimseg")]
    cat = [it.image for it in read_swimcat(shared_data / "cloud-labels" / "swimcat")]
    assert ref(seg) == pytest.approx(0.18, abs=0.005)
    assert ref(cat) == pytest.approx(0.18, abs=0.005)
    for cam, lo, hi in (("wahrsis3", 0.04, 0.08), ("wahrsis4", 0.03, 0.07)):
        paths = sorted((shared_data / "wahrsis-stereo" / cam).glob("*.jpg"))
        assert ref([read_rgb8(p)[0][::4, ::4] for p in paths]) == pytest.approx(
            (lo + hi) / 2, abs=(hi - lo) / 2)
