"""Which camera model a stage maps an archived instrument's images with, read from the archive.

``camera`` names the source:

- ``auto`` (the default of every stage): the stored calibration valid at ``at`` (seed
  chapter 3); without one, the nominal camera of the instrument config
  (:func:`skycast.camera.nominal.nominal_camera`, stated as ``camera_source: nominal``); a
  camera with neither is refused with a message naming ``skycast calibrate``. Never the twin's
  truth.
- ``calibration``: the stored calibration only (an error naming ``skycast calibrate`` without).
- ``nominal``: the instrument config's nominal camera.
- ``truth``: the twin's true camera (``truth_camera/<instrument>``); only when the user names
  it, and what is computed with it is truth-assisted (:mod:`skycast.truth`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from skycast.camera.model import CameraModel
from skycast.camera.nominal import NOMINAL_NOTE, nominal_camera
from skycast.errors import BadInputError

__all__ = ["CAMERA_SOURCES", "ArchiveCamera", "camera_for", "truth_camera"]

CAMERA_SOURCES = ("auto", "calibration", "nominal", "truth")


@dataclass(frozen=True)
class ArchiveCamera:
    """A camera model and where it came from.

    ``source``: ``calibration``, ``nominal`` or ``truth``; ``calibration_id``: the stored
    calibration's id, ``nominal`` or ``twin-truth``; ``note``: the same in words;
    ``truth_assisted``: ``("camera",)`` for the true camera, ``("calibration",)`` for a stored
    calibration seeded from truth, else empty."""

    model: CameraModel
    source: str
    calibration_id: str
    note: str
    truth_assisted: tuple[str, ...] = ()


def truth_camera(arc, site: str, instrument: str) -> CameraModel:
    """The twin's true camera of ``instrument`` (an error when the archive has none)."""
    try:
        attrs = arc.product(site, f"truth_camera/{instrument}").attrs
    except (KeyError, FileNotFoundError, OSError, ValueError):
        raise BadInputError(f"{arc.url}:{site}/{instrument}", f"no truth_camera/{instrument}: "
                            "camera 'truth' needs a twin archive with its ground truth") from None
    return CameraModel.from_dict(json.loads(attrs["camera_model"]))


def camera_for(arc, site: str, instrument: str, camera: str = "auto", at=None) -> ArchiveCamera:
    """The camera model of ``site/instrument`` from source ``camera`` (module docstring).

    ``at``: a time (anything :func:`pandas.Timestamp` reads, naive = UTC) for the calibration
    valid then; None takes the latest."""
    from skycast.storage.calibrations import list_calibrations, load_calibration

    src = f"{arc.url}:{site}/{instrument}"
    if camera not in CAMERA_SOURCES:
        raise BadInputError("camera", f"{camera!r}: use one of {', '.join(CAMERA_SOURCES)}")
    if camera == "truth":
        return ArchiveCamera(truth_camera(arc, site, instrument), "truth", "twin-truth",
                             "TRUTH: the twin's true camera (truth_camera)", ("camera",))
    if camera in ("auto", "calibration") and list_calibrations(arc, site, instrument):
        try:
            model, entry = load_calibration(arc, site, instrument, at=at)
            cid = str(entry.get("id"))
            seeded = tuple(entry.get("truth_assisted") or ())
            note = f"calibration {cid}" + (" (TRUTH: seeded from the twin's true camera)"
                                           if seeded else "")
            return ArchiveCamera(model, "calibration", cid, note, seeded)
        except BadInputError:
            if camera == "calibration":
                raise
    if camera == "calibration":
        raise BadInputError(src, "no calibration stored: run `skycast calibrate`, or use "
                            "camera 'nominal' (the instrument config's circle, north up)")
    inst = arc.instrument_config(site, instrument)
    return ArchiveCamera(nominal_camera(inst, source=src), "nominal", "nominal", NOMINAL_NOTE)
