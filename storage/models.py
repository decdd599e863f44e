"""Reading and writing the learned cloud classifier's model files.

A model is two files: LightGBM's text format (``NAME.txt``, no pickle) and a JSON sidecar
(``NAME.json``: features, run resolution, LightGBM version, training set, the command that
retrains it). The shipped model is package data of ``skycast.detect``
(``skycast/detect/models/learned_twin.txt``); :func:`load_learned_model` reads it (or a given
path) and hands the text and sidecar to
:meth:`skycast.detect.learned.LearnedModel.from_text`, which checks them and builds the
booster. The science package never reads the files itself.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files
from pathlib import Path

from skycast.errors import ConfigError

__all__ = ["SHIPPED_MODEL", "SHIPPED_HDR_MODEL", "ModelFiles", "shipped_model_path", "read_model", "write_model",
           "load_learned_model"]

SHIPPED_MODEL = "learned_twin"
"""Stem of the shipped colour model's files in ``skycast/detect/models/``."""

SHIPPED_HDR_MODEL = "learned_hdr_twin"
"""Stem of the shipped HDR model's files (method ``learned_hdr``)."""


@dataclass(frozen=True)
class ModelFiles:
    """The contents of a model's two files.

    Attributes
    ----------
    text : str
        LightGBM model text.
    meta : dict
        The sidecar JSON.
    source : str
        Path the model was read from (provenance, error messages).
    """

    text: str
    meta: dict
    source: str


def shipped_model_path(name: str = SHIPPED_MODEL) -> Path:
    """Path of a shipped model's text file (package data of ``skycast.detect``); ``name``
    is :data:`SHIPPED_MODEL` or :data:`SHIPPED_HDR_MODEL`."""
    return Path(str(files("skycast.detect") / "models" / f"{name}.txt"))


def read_model(path: str | Path | None = None) -> ModelFiles:
    """Read a model text file and its ``.json`` sidecar (default: the shipped model).

    Raises
    ------
    ConfigError
        One line naming the file: missing, unreadable, or a sidecar that is not JSON.
    """
    p = Path(path) if path else shipped_model_path()
    side = p.with_suffix(".json")
    if not p.is_file() or not side.is_file():
        raise ConfigError(f"{p}: learned cloud model or its sidecar {side.name} not found; "
                          "train one with `skycast detect-train`")
    try:
        text = p.read_text()
        meta = json.loads(side.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read the learned cloud model ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{side}: sidecar is not JSON ({exc.msg}, line {exc.lineno})") from None
    return ModelFiles(text, meta, str(p))


def write_model(path: str | Path, text: str, meta: dict) -> Path:
    """Write a model's text file and its ``.json`` sidecar beside it; returns the text path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    p.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
    return p


@lru_cache(maxsize=4)
def _load(path: str, stamp: tuple[int, int]):
    from skycast.detect.learned import LearnedModel

    f = read_model(path)
    return LearnedModel.from_text(f.text, f.meta, source=f.source)


def _stamp(p: Path) -> tuple[int, int]:
    """Modification times [ns] of a model's two files (-1: missing): the cache key, so that a
    retrained model written over the old one is read again."""
    out = []
    for q in (p, p.with_suffix(".json")):
        try:
            out.append(q.stat().st_mtime_ns)
        except OSError:
            out.append(-1)
    return out[0], out[1]


def load_learned_model(path: str | Path | None = None, *, name: str = SHIPPED_MODEL):
    """The :class:`skycast.detect.learned.LearnedModel` of a model file (default: the shipped
    model ``name``), checked (features known, LightGBM major version) and cached per path and the files'
    modification times.

    Raises
    ------
    ConfigError
        Missing or unreadable files, unknown features, another LightGBM major version.
    """
    p = Path(path) if path is not None else shipped_model_path(name)
    return _load(str(p), _stamp(p))
