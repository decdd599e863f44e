"""Checks every verb runs on its whole input before it writes anything (validate, compute, write).

Each function raises a one-line error naming the option, file or key and what would be valid:
a usage error (exit 2) for an option value the archive or the files contradict (a site, an
instrument, a domain of another site, an output path of the wrong kind), a data error (exit 1,
:class:`~skycast.errors.BadInputError`) for a file whose contents do not fit (an experiment
naming an instrument its archive lacks) and for a well-formed window in which the archive holds
no data for the verb (:func:`require_images_in`; a reversed window is a usage error,
:func:`skycast.flows.cli_options.check_window`). ``skycast compare`` calls :func:`validate_comparison`
before its first forecast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from skycast.errors import BadInputError, UsagePathError
from skycast.flows.cli_options import usage_error
from skycast.times import to_naive_utc_timestamp

__all__ = ["existing_archive", "require_site", "require_instrument", "require_images_in",
           "empty_window", "require_instruments",
           "check_domain_site", "check_out_folder", "check_out_file", "validate_comparison"]


def existing_archive(url: str, option: str = "--archive"):
    """The archive at ``url`` opened read-only; a missing path is a usage error naming it (a
    verb that reads an archive never creates one)."""
    from skycast.storage.archive import Archive

    return Archive(url, "r")


def require_site(arc: Any, site: str, option: str = "--site") -> None:
    """``site`` is one of the archive's sites, else a usage error listing them."""
    sites = arc.sites()
    if site not in sites:
        raise usage_error(option, f"the archive {arc.url} has no site {site!r} (sites: "
                          f"{', '.join(sites) or 'none'})")


def require_instrument(arc: Any, site: str, instrument: str,
                       option: str = "--instrument") -> None:
    """``instrument`` has images at ``site``, else a usage error listing the instruments."""
    require_site(arc, site)
    have = arc.instruments(site)
    if instrument not in have:
        raise usage_error(option, f"site {site!r} of {arc.url} has no instrument "
                          f"{instrument!r} (instruments: {', '.join(have) or 'none'})")


def require_images_in(arc: Any, site: str, instrument: str, start: str | None,
                      end: str | None, *, days: bool) -> int:
    """The number of ``instrument``'s images in the window, which must be at least one; else a
    data error (exit 1, :class:`~skycast.errors.BadInputError`) naming the archive,
    ``--start``/``--end`` and the time range the archive holds: the window itself is valid (a
    reversed one was refused as a usage error before), the archive has nothing in it.

    ``days``: the window is UTC days ``[start, end + 1 day)`` (``detect``, ``calibrate``), else
    the times ``[start, end]`` inclusive (``motion``, ``forecast``).
    """
    import numpy as np
    import pandas as pd

    if start is None and end is None:
        t = arc.image_times(site, instrument)
        if len(t) == 0:
            raise usage_error("--instrument", f"site {site!r} of {arc.url} has no images of "
                              f"{instrument!r}: ingest them first (skycast ingest images)")
        return int(len(t))
    t = pd.DatetimeIndex(np.asarray(arc.image_times(site, instrument), "datetime64[ns]"))
    ok = np.ones(len(t), bool)

    def ts(v: str) -> pd.Timestamp:
        return to_naive_utc_timestamp(v, source="time", timezone="UTC")

    if start is not None:
        ok &= t >= ts(start)
    if end is not None:
        ok &= (t < ts(end) + pd.Timedelta(days=1)) if days else (t <= ts(end))
    n = int(ok.sum())
    if n == 0:
        held = (f"{t.min():%Y-%m-%dT%H:%M:%S}Z to {t.max():%Y-%m-%dT%H:%M:%S}Z" if len(t)
                else "none")
        raise empty_window(arc.url, f"no images of {site}/{instrument} in {start or '...'}.."
                           f"{end or '...'} (the archive holds {held}); give a window with "
                           "images")
    return n


def empty_window(where: str, what: str, options: str = "--start/--end") -> BadInputError:
    """The data error of a valid window in which ``where`` (an archive, a product, a pair)
    holds nothing the verb can use: ``where: options: what`` (exit 1, every verb with a window:
    README "Exit codes")."""
    return BadInputError(where, f"{options}: {what}")


def require_instruments(archive: str, site: str, instruments=(), start: str | None = None,
                        end: str | None = None, *, days: bool = True, every: bool = True):
    """The archive (read-only) and the instruments a verb works on, checked before it writes
    anything: ``site`` is in the archive, each named instrument has images, in the window
    ``start``..``end`` where one is given (:func:`require_images_in`, ``days`` as there). With
    none named: ``every`` takes the site's instruments with images in the window (at least
    one, else the error of the first; none at all is a data error naming ``skycast ingest
    images``), else ``[]`` (the verb picks its instruments itself).

    Returns ``(archive, instruments)``."""
    import typer

    arc = existing_archive(archive)
    require_site(arc, site)
    named = list(instruments or [])
    for inst in named:
        require_instrument(arc, site, inst)
    if named:
        for inst in named:
            require_images_in(arc, site, inst, start, end, days=days)
        return arc, named
    if not every:
        return arc, []
    insts = arc.instruments(site)
    if not insts:
        raise BadInputError(f"{archive}:{site}", "no images of any instrument: ingest images "
                            "first (skycast ingest images)")

    def has(inst: str) -> bool:
        try:
            return require_images_in(arc, site, inst, start, end, days=days) > 0
        except (BadInputError, typer.BadParameter):  # no images (in the window)
            return False

    with_images = [i for i in insts if has(i)]
    if not with_images:
        require_images_in(arc, site, insts[0], start, end, days=days)  # raises, naming it
    return arc, with_images


def check_domain_site(domain: str, site: str, option: str = "--domain"):
    """The forecast domain (a path or a shipped id) loaded, and of ``site``; else an error."""
    from skycast.tasks.forecast_inputs import load_domain

    dom = load_domain(domain)
    if dom.site != site:
        raise usage_error(option, f"{domain}: domain {dom.id!r} is of site {dom.site!r}, not "
                          f"{site!r}; give a domain whose site: is {site!r}")
    return dom


def check_out_folder(path: str | Path | None, option: str = "--out") -> None:
    """An output folder: absent (it is made) or a folder; a file there is a usage error."""
    if path is None:
        return
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsagePathError(f"{p}: {option} is a file; give a folder (it is created if "
                             "missing)")


def check_out_file(path: str | Path | None, option: str = "--out") -> None:
    """An output file: its folder must exist and the path must not be a folder."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise UsagePathError(f"{p}: {option} is a folder; give a file name")
    if not p.parent.is_dir():
        raise UsagePathError(f"{p}: {option}: the folder {p.parent} does not exist")


def validate_comparison(exp: Any, out_dir: str | Path | None, source: str = "experiment"
                        ) -> None:
    """Everything ``skycast compare`` needs, checked before its first write.

    Every instrument's archive exists and has the site and the instrument; the domain is of
    that site; the named targets are in the domain and each has measurements of the
    experiment's variable at the site; every instrument has images in the experiment's days
    (else a data error naming the file); ``out_dir`` is not a file. ``source`` (the experiment
    file) is named in data errors.
    """
    from skycast.storage.archive import Archive
    from skycast.tasks.forecast_inputs import load_domain

    check_out_folder(out_dir)
    dom = load_domain(exp.domain)
    ids = [t.id for t in dom.targets] + [p.id for p in dom.points]
    if exp.targets:
        unknown = [t for t in exp.targets if t not in ids]
        if unknown:
            raise BadInputError(source, f"targets: {unknown} not in domain {dom.id!r} "
                                f"(targets: {ids})")
    for inst in exp.instruments:
        url, site = exp.archive_of(inst), exp.site_of(inst)
        where = f"instruments[{inst.label}]"
        try:
            arc = Archive(url, "r")
        except UsagePathError as exc:
            raise BadInputError(source, f"{where}: archive: {exc}") from None
        if site not in arc.sites():
            raise BadInputError(source, f"{where}: site {site!r} is not in {url} (sites: "
                                f"{arc.sites()})")
        have = arc.instruments(site)
        if inst.instrument not in have:
            raise BadInputError(source, f"{where}: instrument {inst.instrument!r} is not in "
                                f"{url} site {site!r} (instruments: {have})")
        if dom.site != site:
            raise BadInputError(source, f"domain: {exp.domain} is of site {dom.site!r}, not "
                                f"{site!r} ({where})")
        try:  # the experiment's days must hold images of the instrument
            require_images_in(arc, site, inst.instrument, exp.start.isoformat(),
                              exp.end.isoformat(), days=True)
        except BadInputError as exc:
            raise BadInputError(source, f"{where}: start/end: {exc.reason.split(': ', 1)[-1]}"
                                ) from None
        if exp.targets:
            missing = _unmeasured(arc, site, dom, list(exp.targets), exp.variable)
            if missing:
                raise BadInputError(source, f"targets: {missing} have no {exp.variable} "
                                    f"measurements at site {site!r} of {url}; measured "
                                    "targets are listed by `skycast info`")


def _unmeasured(arc: Any, site: str, dom: Any, targets: list[str], variable: str) -> list[str]:
    """The targets with no sensor station of their id in the site's sensor tables (a target's
    measurements are the station of the same id, :func:`skycast.tasks.forecast_inputs.
    measured_kt`)."""
    stations: set[str] = set()
    for net in arc.networks(site):
        try:
            stations |= {str(s) for s in arc.sensors(site, net)["station"].values}
        except Exception:  # noqa: BLE001 - an unreadable table measures nothing
            continue
    return [t for t in targets if t not in stations]
