"""Read configuration files (YAML) from local paths or fsspec URLs and validate them."""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path
from typing import TypeVar

import fsspec
from pydantic import BaseModel

from skycast.config import CONFIG_KINDS, parse_config
from skycast.errors import ConfigError
from skycast.storage.protocols import missing_protocol_message

M = TypeVar("M", bound=BaseModel)


def read_text(url: str | Path) -> str:
    """Read a UTF-8 text file from a local path or fsspec URL.

    Raises
    ------
    ConfigError
        One line naming the file: not found, a folder, not readable, not UTF-8 text, or an
        fsspec protocol whose package is not installed (``s3://`` needs ``skycast[s3]``).
    """
    name = str(url)
    if "://" not in name and Path(name).is_dir():
        raise ConfigError(f"{name}: is a folder, not a configuration file")
    try:
        with fsspec.open(name, "rt", encoding="utf-8") as fh:
            return fh.read()
    except FileNotFoundError:
        raise ConfigError(f"{name}: configuration file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{name}: is a folder, not a configuration file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{name}: not UTF-8 text ({exc.reason} at byte {exc.start}); save "
                          "the configuration as UTF-8") from None
    except ImportError as exc:
        raise ConfigError(f"{name}: {missing_protocol_message(name, exc)}") from None
    except (PermissionError, OSError) as exc:
        raise ConfigError(f"{name}: cannot read ({exc.strerror or exc})") from None


def load_config(url: str | Path, model: type[M] | str) -> M:
    """Load and validate one YAML config file.

    Parameters
    ----------
    url : path or fsspec URL
    model : a model class or a kind name (``site``, ``instrument``, ``sensors``, ``domain``)
    """
    if isinstance(model, str):
        try:
            model = CONFIG_KINDS[model]
        except KeyError:
            raise ConfigError(f"unknown config kind {model!r}; known: {sorted(CONFIG_KINDS)}") from None
    return parse_config(read_text(url), model, source=str(url))


def default_configs_dir() -> Path:
    """The default configurations shipped with the package (``skycast.configs``).

    The same folder as ``configs/`` in a source checkout; in an installed package it lies in
    site-packages. Users pass their own folders with ``--configs DIR``.
    """
    return Path(str(files("skycast.configs")))


SHIPPED_FOLDERS = ("domains", "experiments", "instruments", "nightly", "pairs", "sensors", "sites",
                   "siting", "twin")
"""The folders of the shipped configurations (``skycast.configs``), one per kind of file."""


def shipped_ids(folder: str) -> list[str]:
    """The ids (file stems) of the shipped configurations in ``folder`` (e.g. ``pairs``)."""
    d = default_configs_dir() / folder
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def resolve_config(value: str | Path, folder: str) -> str:
    """The file a config option names: a path if it exists, else a shipped id.

    Parameters
    ----------
    value : str or path
        A path or fsspec URL of a YAML file; else the id of a shipped configuration in
        ``folder`` (``wahrsis`` for ``pairs``), the shipped file's name (``wahrsis.yaml``) or
        its source-checkout path (``configs/pairs/wahrsis.yaml``).
    folder : str
        One of :data:`SHIPPED_FOLDERS`.

    Returns
    -------
    str
        The path (or URL) to read.

    Raises
    ------
    ConfigError
        One line: no such file and no shipped id of that name, listing the shipped ids.
    """
    name = str(value)
    if "://" in name:
        return name
    p = Path(name)
    if p.is_file():
        return name
    if p.is_dir():
        raise ConfigError(f"{name}: is a folder, not a configuration file")
    root = default_configs_dir()
    cands = []
    parts = p.parts
    if len(parts) == 1:
        cands.append(root / folder / (name if p.suffix in (".yaml", ".yml") else f"{name}.yaml"))
    if "configs" in parts[:-1]:  # configs/pairs/wahrsis.yaml, as in a source checkout
        rest = parts[len(parts) - parts[::-1].index("configs"):]
        cands.append(root.joinpath(*rest))
    for c in cands:
        if c.is_file():
            return str(c)
    ids = shipped_ids(folder)
    raise ConfigError(f"{name}: no such file, and no shipped {folder} config of that id "
                      f"(shipped: {', '.join(ids) or 'none'}; `skycast examples list` shows "
                      "them, `skycast examples copy DIR` writes them out)")


def copy_shipped(dest: str | Path, *, folders: list[str] | None = None,
                 overwrite: bool = False) -> list[str]:
    """Write the shipped configurations to ``dest/<folder>/<id>.yaml``.

    Existing files are left alone unless ``overwrite``; returns the files written.
    """
    root = default_configs_dir()
    dest = Path(dest)
    written = []
    for folder in folders or SHIPPED_FOLDERS:
        if folder not in SHIPPED_FOLDERS:
            raise ConfigError(f"{folder}: not a folder of shipped configs (folders: "
                              f"{', '.join(SHIPPED_FOLDERS)})")
        for src in sorted((root / folder).glob("*.yaml")):
            out = dest / folder / src.name
            if out.exists() and not overwrite:
                continue
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = out.with_name(out.name + ".tmp")
            tmp.write_bytes(src.read_bytes())
            os.replace(tmp, out)
            written.append(str(out))
    return written


def default_data_dir() -> Path | None:
    """The real recorded data folder: ``$SKYCAST_SHARED_DATA``, else ``../shared/data`` from the
    working directory, else ``../shared/data`` beside a source checkout; None when none exists."""
    env = os.environ.get("SKYCAST_SHARED_DATA")
    cands = [Path(env)] if env else []
    cands += [Path.cwd().parent / "shared" / "data",
              default_configs_dir().parent.parent / "shared" / "data"]
    for cand in cands:
        if cand.is_dir():
            return cand.resolve()
    return None


def write_config_file(path: str | Path, cfg: BaseModel, *, header: str | None = None) -> None:
    """Write a config model as YAML (defaults left out, so the file stays short), atomically.

    The file round-trips through :func:`load_config`.
    """
    import yaml

    data = cfg.model_dump(mode="json", exclude_defaults=True)
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    if header:
        text = "".join(f"# {line}\n" for line in header.splitlines()) + text
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, p)
