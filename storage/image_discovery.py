"""Sky-image files found and timed: discovery, timestamps, exposure-bracket grouping.

Seed chapter 2 describes the capture (exposure brackets of linear raw frames for a USI; 8-bit
JPEG brackets or single frames for generic cameras). Reading and checking the files found is
:mod:`skycast.storage.images` (which re-exports these names).

Timestamps come from the file name (``InstrumentConfig.filename_time_regex`` with a named group
``ts`` and ``filename_time_format``) or from EXIF ``DateTimeOriginal`` (``time_source: exif``);
both are camera-clock times in ``SiteConfig.camera_timezone`` and are converted to UTC.

Bad input (each raises :class:`~skycast.errors.BadInputError` naming the file, or, in
:func:`discover`, becomes a :class:`Rejected` entry when ``skip_bad=True``): unparseable or
missing timestamps, two files for the same time and exposure (duplicate), a bracket missing an
exposure, unknown exposure labels.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import pandas as pd

from skycast.config import InstrumentConfig, SiteConfig
from skycast.errors import BadInputError
from skycast.times import to_utc_timestamp

__all__ = [
    "IMAGE_SUFFIXES",
    "ImageFile",
    "Capture",
    "Rejected",
    "Discovery",
    "parse_filename_time",
    "exif_time",
    "file_time",
    "exposure_label",
    "discover",
]

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".npy")
_COMMON_FORMATS = ("%Y-%m-%d-%H-%M-%S", "%Y-%m-%d_%H-%M-%S", "%Y-%m-%dT%H-%M-%S",
                   "%Y-%m-%dT%H:%M:%S", "%Y-%m-%d_%H%M%S", "%Y-%m-%dT%H%M%S", "%Y%m%d%H%M%S",
                   "%Y%m%d_%H%M%S", "%Y%m%dT%H%M%S")


@dataclass(frozen=True)
class ImageFile:
    """One image file with its UTC time and exposure label (None for single frames)."""

    path: Path
    time: pd.Timestamp
    exposure: str | None = None


@dataclass
class Capture:
    """All files of one capture time: one file, or one per exposure in exposure order."""

    time: pd.Timestamp
    files: list[Path]
    exposure_times_s: tuple[float, ...] = ()

    @property
    def is_bracket(self) -> bool:
        return len(self.exposure_times_s) > 1


@dataclass(frozen=True)
class Rejected:
    """A file (or capture) left out of ingestion, with the reason."""

    source: str
    reason: str
    kind: str = "image"


@dataclass
class Discovery:
    """Result of :func:`discover`: captures in time order and rejected inputs."""

    captures: list[Capture] = field(default_factory=list)
    rejected: list[Rejected] = field(default_factory=list)


# ----------------------------------------------------------------------------------------------
# timestamps
# ----------------------------------------------------------------------------------------------


def parse_filename_time(path: str | Path, instrument: InstrumentConfig,
                        timezone: str = "UTC") -> pd.Timestamp:
    """UTC time from a file name, read as camera-clock time in ``timezone``.

    Raises
    ------
    BadInputError
        If the pattern does not match or the matched text is not a valid time.
    """
    name = Path(path).name
    m = re.search(instrument.filename_time_regex, name)
    if not m or "ts" not in m.groupdict() or m.group("ts") is None:
        raise BadInputError(str(path), f"no timestamp matching {instrument.filename_time_regex!r}"
                            " in the file name")
    text = m.group("ts")
    fmts = (instrument.filename_time_format,) if instrument.filename_time_format else _COMMON_FORMATS
    for fmt in fmts:
        try:
            naive = datetime.strptime(text, fmt)
            break
        except ValueError:
            continue
    else:
        raise BadInputError(str(path), f"unparseable timestamp {text!r} in the file name "
                            f"(formats tried: {', '.join(fmts)})")
    return to_utc_timestamp(naive, source=str(path), timezone=timezone)


def exif_time(path: str | Path, timezone: str = "UTC") -> pd.Timestamp:
    """UTC time from EXIF ``DateTimeOriginal`` (camera clock in ``timezone``).

    An EXIF ``OffsetTimeOriginal``, when present, overrides ``timezone``.
    """
    from PIL import Image

    try:
        with Image.open(path) as im:
            exif = im.getexif()
            sub = exif.get_ifd(0x8769)  # Exif IFD
    except Exception as exc:  # noqa: BLE001 - PIL raises many types on corrupt files
        raise BadInputError(str(path), f"cannot read EXIF: {exc}") from None
    text = sub.get(0x9003) or exif.get(0x0132)  # DateTimeOriginal, else DateTime
    if not text:
        raise BadInputError(str(path), "no EXIF DateTimeOriginal")
    try:
        naive = datetime.strptime(str(text).strip("\x00 "), "%Y:%m:%d %H:%M:%S")
    except ValueError:
        raise BadInputError(str(path), f"unparseable EXIF DateTimeOriginal {text!r}") from None
    offset = sub.get(0x9011)  # OffsetTimeOriginal, e.g. "+08:00"
    if offset and re.fullmatch(r"[+-]\d{2}:\d{2}", str(offset).strip()):
        timezone = "UTC" + str(offset).strip()
    return to_utc_timestamp(naive, source=str(path), timezone=timezone)


def file_time(path: str | Path, instrument: InstrumentConfig, timezone: str) -> pd.Timestamp:
    """The UTC time of a file from its name or EXIF, as the instrument config says."""
    if instrument.time_source == "exif":
        return exif_time(path, timezone)
    return parse_filename_time(path, instrument, timezone)


def exposure_label(path: str | Path, instrument: InstrumentConfig) -> str | None:
    """The bracket-member label of a file (``exposure_regex`` group ``exp``), None if unset."""
    if not instrument.exposure_regex:
        return None
    m = re.search(instrument.exposure_regex, Path(path).name)
    if not m or m.groupdict().get("exp") is None:
        raise BadInputError(str(path), f"no exposure label matching "
                            f"{instrument.exposure_regex!r} in the file name")
    return m.group("exp")


# ----------------------------------------------------------------------------------------------
# discovery and grouping
# ----------------------------------------------------------------------------------------------


def _listing(source: str | Path | list, recursive: bool) -> list[Path]:
    if isinstance(source, list | tuple):
        return sorted(Path(p) for p in source)
    p = Path(source)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise BadInputError(str(p), "no such file or folder")
    it = p.rglob("*") if recursive else p.glob("*")
    found = sorted(f for f in it if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES)
    if not found:
        raise BadInputError(str(p), f"no image files ({', '.join(IMAGE_SUFFIXES)}) in this "
                            f"folder{' or its sub-folders' if recursive else ''}")
    return found


def discover(
    source: str | Path | list,
    instrument: InstrumentConfig,
    site: SiteConfig | None = None,
    *,
    recursive: bool = True,
    skip_bad: bool = False,
) -> Discovery:
    """Find image files, time them (UTC), group exposure brackets, check for clock problems.

    Parameters
    ----------
    source : folder, file or list of files
    instrument : InstrumentConfig
        File-name patterns, exposure labels and times.
    site : SiteConfig, optional
        Its ``camera_timezone`` is the zone of the camera clock (default UTC).
    recursive : bool
        Search sub-folders.
    skip_bad : bool
        Return bad files/captures as :class:`Rejected` entries instead of raising.

    Returns
    -------
    Discovery
        ``captures`` sorted by time; files of a bracket in ``exposure_labels`` order.

    Raises
    ------
    BadInputError
        Unparseable timestamp, unknown exposure label, duplicate file for a time (and
        exposure), bracket missing an exposure, camera clock going backwards (file order by name
        against time order), unless ``skip_bad``.
    """
    tz = site.camera_timezone if site is not None else "UTC"
    out = Discovery()

    def bad(src: str, reason: str) -> None:
        if not skip_bad:
            raise BadInputError(src, reason)
        out.rejected.append(Rejected(src, reason))

    files: list[ImageFile] = []
    untimed: list[tuple[Path, str | None, str]] = []  # (file, exposure label, reason)
    for f in _listing(source, recursive):
        try:
            lab = exposure_label(f, instrument) if instrument.exposure_regex else None
        except BadInputError as exc:
            bad(exc.source, exc.reason)
            continue
        try:
            t = file_time(f, instrument, tz)
        except BadInputError as exc:
            bad(exc.source, exc.reason)
            untimed.append((f, lab, exc.reason))
            continue
        if lab is not None and instrument.exposure_labels and lab not in instrument.exposure_labels:
            bad(str(f), f"unknown exposure label {lab!r}; expected one of "
                f"{list(instrument.exposure_labels)}")
            continue
        files.append(ImageFile(f, t, lab))
    # clock going backwards: with names that sort in capture order (a sequence number or a
    # timestamp), a later name with an earlier time means the camera clock was set back.
    if instrument.time_source == "exif":
        by_name = sorted(files, key=lambda x: x.path.name)
        latest: ImageFile | None = None
        for x in by_name:
            if latest is not None and x.time < latest.time - pd.Timedelta(seconds=1):
                bad(str(x.path), f"camera clock went backwards: {x.time.isoformat()} after "
                    f"{latest.time.isoformat()} ({latest.path.name})")
                files.remove(x)
                continue
            if latest is None or x.time > latest.time:
                latest = x
    groups: dict[pd.Timestamp, list[ImageFile]] = {}
    for x in files:
        groups.setdefault(x.time, []).append(x)
    labels = list(instrument.exposure_labels)
    for t in sorted(groups):
        members = groups[t]
        if labels:
            seen: dict[str, ImageFile] = {}
            for x in members:
                if x.exposure in seen:
                    bad(str(x.path), f"duplicate timestamp {t.isoformat()} for exposure "
                        f"{x.exposure!r} (also {seen[x.exposure].path.name})")
                else:
                    seen[x.exposure] = x
            missing = [lab for lab in labels if lab not in seen]
            if missing:
                members_txt = ", ".join(str(x.path) for x in members)
                cause = _untimed_member(members, missing, untimed)
                if cause is None:
                    bad(members_txt, f"bracket at {t.isoformat()} is missing exposure(s) "
                        f"{missing}")
                else:  # the missing member is a file whose own timestamp was refused
                    bad(f"{cause[0]}, {members_txt}",
                        f"bracket at {t.isoformat()} is missing exposure(s) {missing}: "
                        f"{cause[0].name} has that exposure but its timestamp was refused "
                        f"({cause[2]})")
                continue
            out.captures.append(Capture(t, [seen[lab].path for lab in labels],
                                        tuple(instrument.exposure_times_s)))
        else:
            if len(members) > 1:
                for x in members[1:]:
                    bad(str(x.path), f"duplicate timestamp {t.isoformat()} (also "
                        f"{members[0].path.name})")
            et = tuple(instrument.exposure_times_s[:1])
            out.captures.append(Capture(t, [members[0].path], et))
    return out


def _untimed_member(members: list[ImageFile], missing: list[str],
                    untimed: list[tuple[Path, str | None, str]]
                    ) -> tuple[Path, str | None, str] | None:
    """The refused file most likely to be a bracket's missing member: one with a missing
    exposure label whose name is closest to the members' names (at least 80 % alike)."""
    from difflib import SequenceMatcher

    best, score = None, 0.8
    for cand in untimed:
        if cand[1] not in missing:
            continue
        r = max(SequenceMatcher(None, cand[0].name, x.path.name).ratio() for x in members)
        if r > score:
            best, score = cand, r
    return best

