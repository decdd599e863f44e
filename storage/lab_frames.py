"""Plain lab folders of raw frames: the contract of ``skycast characterise`` (no archive needed).

A lab folder holds single-channel 16-bit PNG or TIFF frames named
``<exposure in ms>ms_<repeat>.<ext>``, for example ``12.5ms_03.png`` (exposure 12.5 ms, repeat
3). Counts are read as stored (LSB-aligned); ``shift`` right-shifts data stored MSB-aligned
(4 bits, ``--shift 4`` on the command line, for 12-bit counts in the top bits of 16). Raw Bayer frames are read the same way
(the pattern is the analysis's business). Files that are not PNG or TIFF are ignored (notes,
truth files); a PNG/TIFF whose name does not follow the pattern is bad input. Frames at 0 ms
(``0ms_00.png``) are bias frames, as a lab series records them first: the analyses use their
per-pixel mean as the bias when no dark series is given (:attr:`LabSeries.bias_frames`).

Bad input, each a :class:`~skycast.errors.BadInputError` naming the file: a name without an
exposure time, a duplicate (exposure, repeat), a single frame, frames of mixed sizes, 8-bit or
colour frames, counts above the bit depth's full scale (with a hint at the shift), truncated
or corrupt files.

:func:`write_lab_frame` writes the same format (the twin's characterisation scenes use it, so a
twin camera is read exactly as a real one).
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skycast.characterise.stack import Level
from skycast.errors import BadInputError

__all__ = ["LAB_NAME", "FRAME_SUFFIXES", "LabFrame", "LabSeries", "open_lab_series",
           "read_lab_frame", "write_lab_frame", "lab_frame_name", "read_patch_table"]

LAB_NAME = re.compile(r"^(?P<ms>\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)ms_(?P<rep>\d+)$")
FRAME_SUFFIXES = (".png", ".tif", ".tiff")
_EXAMPLE = "<exposure in ms>ms_<repeat>.<png|tif>, e.g. 12.5ms_03.png"


@dataclass(frozen=True)
class LabFrame:
    """One frame of a lab folder."""

    path: Path
    exposure_ms: float
    repeat: int

    @property
    def exposure_s(self) -> float:
        return self.exposure_ms / 1e3


def lab_frame_name(exposure_ms: float, repeat: int, ext: str = "png") -> str:
    """The contract's file name, e.g. ``lab_frame_name(12.5, 3) == '12.5ms_03.png'``."""
    ms = f"{float(exposure_ms):.6g}"
    if "e" in ms:  # keep plain decimals (1e-05 -> 0.00001)
        ms = np.format_float_positional(float(exposure_ms), trim="-")
    return f"{ms}ms_{int(repeat):02d}.{ext.lstrip('.')}"


def _header(path: Path) -> tuple[tuple[int, int], str]:
    from PIL import Image

    try:
        with Image.open(path) as im:
            return im.size, im.mode
    except Exception as exc:  # noqa: BLE001 - PIL raises many types on corrupt files
        raise BadInputError(str(path), f"not a readable PNG/TIFF image ({type(exc).__name__}: "
                            f"{exc})") from None


def read_lab_frame(path: str | Path, *, shift: int = 0, full_scale: int | None = None
                   ) -> np.ndarray:
    """Read one 16-bit single-channel frame as (H, W) uint16 counts, shifted right by ``shift``.

    Raises
    ------
    BadInputError
        Truncated or corrupt file, 8-bit or colour data, counts above ``full_scale``.
    """
    import cv2

    p = Path(path)
    if p.suffix.lower() == ".png":  # OpenCV may decode a truncated PNG without complaint
        try:
            with open(p, "rb") as fh:
                fh.seek(max(0, p.stat().st_size - 12))
                tail = fh.read()
        except OSError as exc:
            raise BadInputError(str(p), f"cannot read the file: {exc}") from None
        if b"IEND" not in tail:
            raise BadInputError(str(p), "truncated or corrupt PNG (no IEND chunk)")
    arr = None
    try:
        arr = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        arr = None
    if arr is None:  # OpenCV could not decode it: let PIL say why
        from PIL import Image

        try:
            with Image.open(p) as im:
                im.load()
                arr = np.asarray(im)
        except Exception as exc:  # noqa: BLE001
            raise BadInputError(str(p), f"truncated or corrupt image ({type(exc).__name__}: "
                                f"{exc})") from None
    if arr.ndim != 2:
        raise BadInputError(str(p), f"expected a single-channel raw frame, got shape "
                            f"{arr.shape} (colour image?)")
    if arr.dtype != np.uint16:
        raise BadInputError(str(p), f"expected 16-bit counts, got {arr.dtype} (the lab contract "
                            "is 16-bit PNG or TIFF)")
    if shift:
        arr = arr >> np.uint16(shift)
    if full_scale is not None:
        mx = int(arr.max())
        if mx > full_scale:
            hint = ""
            if not shift:
                k = int(np.floor(np.log2(mx + 1))) + 1
                bits = int(np.log2(full_scale + 1))
                hint = (f"; data stored MSB-aligned? read with a right shift of "
                        f"{max(16 - bits, 1)} bits"
                        if k > bits else "")
            raise BadInputError(str(p), f"count {mx} exceeds the {int(np.log2(full_scale + 1))}"
                                f"-bit full scale {full_scale}{hint}")
    return np.ascontiguousarray(arr)


@dataclass
class LabSeries:
    """A validated lab folder: frames sorted by exposure then repeat.

    Attributes
    ----------
    folder : Path
    frames : list of LabFrame
    shape : (H, W) [px]
    shift : right shift applied on reading
    full_scale : largest valid count after the shift
    """

    folder: Path
    frames: list[LabFrame]
    shape: tuple[int, int]
    shift: int
    full_scale: int

    @property
    def exposures_s(self) -> list[float]:
        return sorted({f.exposure_s for f in self.frames})

    @property
    def bias_frames(self) -> list[LabFrame]:
        """The 0-ms frames (bias frames; empty when the series has none)."""
        return [f for f in self.frames if f.exposure_ms == 0]

    def repeats(self, exposure_s: float) -> list[LabFrame]:
        return [f for f in self.frames if abs(f.exposure_s - exposure_s) <= 1e-12 * exposure_s]

    def read(self, frame: LabFrame) -> np.ndarray:
        return read_lab_frame(frame.path, shift=self.shift, full_scale=self.full_scale)

    def iter_frames(self, frames: Sequence[LabFrame] | None = None, *, prefetch: int = 2
                    ) -> Iterator[tuple[LabFrame, np.ndarray]]:
        """Decoded frames in order, ``prefetch`` of them read ahead on a thread (decoding
        overlaps the analysis; at most ``prefetch + 1`` frames are in memory)."""
        from concurrent.futures import ThreadPoolExecutor

        todo = list(self.frames if frames is None else frames)
        if prefetch <= 0:
            for f in todo:
                yield f, self.read(f)
            return
        with ThreadPoolExecutor(max_workers=1) as pool:
            futs = [pool.submit(self.read, f) for f in todo[:prefetch]]
            for i, f in enumerate(todo):
                arr = futs[i].result()
                futs[i] = None
                if i + prefetch < len(todo):
                    futs.append(pool.submit(self.read, todo[i + prefetch]))
                yield f, arr

    def levels(self, *, prefetch: int = 2) -> Iterator[Level]:
        """One :class:`~skycast.characterise.stack.Level` per exposure (shortest first), the
        frames decoded lazily with read-ahead (:meth:`iter_frames`)."""
        stream = self.iter_frames(prefetch=prefetch)
        pending: list = []

        def take(t: float):
            while True:
                if pending:
                    f, a = pending.pop()
                else:
                    try:
                        f, a = next(stream)
                    except StopIteration:
                        return
                if abs(f.exposure_s - t) > 1e-12 * t:
                    pending.append((f, a))
                    return
                yield str(f.path), a

        for t in self.exposures_s:
            gen = take(t)
            yield Level(t, gen)
            for _ in gen:  # a consumer that stopped early: skip the rest of the level
                pass

    def brackets(self, exposure_times_s: Sequence[float] | None = None
                 ) -> Iterator[tuple[str, np.ndarray]]:
        """Repeats as brackets: ``(source, (n, H, W))`` for every repeat number present at all
        of the exposures (default: every exposure of the folder), shortest first.

        Raises
        ------
        BadInputError
            An exposure of the bracket missing from the folder, or no repeat present at all.
        """
        times = list(exposure_times_s) if exposure_times_s is not None else self.exposures_s
        by_t = []
        for t in times:
            members = {f.repeat: f for f in self.repeats(t)}
            if not members:
                raise BadInputError(str(self.folder), f"no frames at {t * 1e3:g} ms for the "
                                    f"bracket {[round(x * 1e3, 6) for x in times]} ms")
            by_t.append(members)
        common = sorted(set.intersection(*(set(m) for m in by_t)))
        if not common:
            raise BadInputError(str(self.folder), "no repeat number is present at every "
                                "exposure of the bracket")
        for r in common:
            files = [m[r] for m in by_t]
            yield (", ".join(str(f.path.name) for f in files),
                   np.stack([self.read(f) for f in files]))


def open_lab_series(folder: str | Path, *, shift: int = 0, bit_depth: int = 12,
                    min_frames: int = 2) -> LabSeries:
    """List, name-check and size-check a lab folder (headers only; no frame is decoded).

    Parameters
    ----------
    folder : path of the folder
    shift : right shift for MSB-aligned data [bits], 0..15
    bit_depth : bits of the counts after the shift (full scale ``2**bit_depth - 1``)
    min_frames : fewer frames is bad input (a single frame cannot characterise anything)

    Raises
    ------
    BadInputError
        Naming the folder or the file (module docstring).
    """
    d = Path(folder)
    if not d.is_dir():
        raise BadInputError(str(d), "no such folder")
    if not 0 <= int(shift) <= 15:
        raise BadInputError(str(d), f"shift {shift} must be 0..15 bits")
    if not 1 <= int(bit_depth) <= 16:
        raise BadInputError(str(d), f"bit depth {bit_depth} must be 1..16")
    frames: list[LabFrame] = []
    seen: dict[tuple[float, int], Path] = {}
    for p in sorted(d.iterdir()):
        if not p.is_file() or p.suffix.lower() not in FRAME_SUFFIXES:
            continue
        m = LAB_NAME.match(p.stem)
        if m is None:
            raise BadInputError(str(p), f"file name gives no exposure time: expected {_EXAMPLE}")
        ms = float(m.group("ms"))
        if not np.isfinite(ms) or ms < 0:
            raise BadInputError(str(p), f"exposure time {m.group('ms')} ms must be 0 (bias "
                                "frames) or positive")
        rep = int(m.group("rep"))
        key = (round(ms, 9), rep)
        if key in seen:
            raise BadInputError(str(p), f"duplicate frame: exposure {ms:g} ms, repeat {rep} "
                                f"is also {seen[key].name}")
        seen[key] = p
        frames.append(LabFrame(p, ms, rep))
    if not frames:
        raise BadInputError(str(d), f"no frames named {_EXAMPLE}")
    if len(frames) < min_frames:
        raise BadInputError(str(frames[0].path), f"a single frame: characterisation needs a "
                            f"series (at least {min_frames} frames)")
    frames.sort(key=lambda f: (f.exposure_ms, f.repeat))
    size0, mode0 = _header(frames[0].path)
    sizes: dict[tuple[int, int], list[Path]] = {}
    for f in frames:
        size, mode = (size0, mode0) if f is frames[0] else _header(f.path)
        if mode not in ("I;16", "I;16B", "I;16L", "I;16N", "I"):
            raise BadInputError(str(f.path), f"image mode {mode!r}: expected a single-channel "
                                "16-bit frame")
        sizes.setdefault(size, []).append(f.path)
    if len(sizes) > 1:
        common = max(sizes, key=lambda s: len(sizes[s]))
        odd = next(p for s, ps in sizes.items() if s != common for p in ps)
        osz = next(s for s, ps in sizes.items() if odd in ps)
        raise BadInputError(str(odd), f"frame is {osz[0]}x{osz[1]} px but the series is "
                            f"{common[0]}x{common[1]} px (mixed sizes)")
    w, h = size0
    return LabSeries(d, frames, (h, w), int(shift), (1 << int(bit_depth)) - 1)


def write_lab_frame(folder: str | Path, exposure_ms: float, repeat: int, frame: np.ndarray, *,
                    ext: str = "png", name: str | None = None) -> Path:
    """Write one (H, W) uint16 frame as ``<folder>/<exposure>ms_<repeat>.<ext>`` (16-bit), or
    as ``<folder>/<name>`` when a name is given (timed captures for ingest)."""
    import cv2

    a = np.asarray(frame)
    if a.ndim != 2 or a.dtype != np.uint16:
        raise BadInputError("lab frame", f"need an (H, W) uint16 frame, got {a.shape} {a.dtype}")
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    p = d / (name or lab_frame_name(exposure_ms, repeat, ext))
    # PNG: fast zlib level 1; TIFF: uncompressed (twice the disk of LZW, decodes several
    # times faster: what a streaming characterisation of thousands of frames wants)
    params = ([cv2.IMWRITE_PNG_COMPRESSION, 1] if p.suffix.lower() == ".png"
              else [cv2.IMWRITE_TIFF_COMPRESSION, 1])
    if not cv2.imwrite(str(p), a, params):
        raise BadInputError(str(p), "could not write the frame")
    return p


def read_patch_table(path: str | Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """A colour chart's patch table: CSV with columns ``row0,row1,col0,col1,r,g,b`` (boxes in
    pixels, half-open; reference linear RGB) and optionally ``name``.

    Returns (boxes (N, 4) int, reference (N, 3) float, names).

    Raises
    ------
    BadInputError
        Missing file or column, non-numeric values (row named).
    """
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise BadInputError(str(p), "patch table not found")
    try:
        df = pd.read_csv(p)
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise BadInputError(str(p), f"not a readable CSV file: {exc}") from None
    cols = ["row0", "row1", "col0", "col1", "r", "g", "b"]
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise BadInputError(str(p), f"missing column(s) {missing}; expected {','.join(cols)}")
    num = df[cols].apply(pd.to_numeric, errors="coerce")
    bad = num.isna().any(axis=1)
    if bad.any():
        raise BadInputError(str(p), f"row {int(np.flatnonzero(bad.to_numpy())[0]) + 2}: "
                            "not a number")
    names = [str(v) for v in df["name"]] if "name" in df.columns else [str(i) for i in
                                                                       range(len(df))]
    return (num[cols[:4]].to_numpy(np.int64), num[cols[4:]].to_numpy(np.float64), names)
