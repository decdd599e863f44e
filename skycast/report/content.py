"""What a report holds: sections of text, tables, figures and notes (rendering is elsewhere)."""

from __future__ import annotations

import io
import re
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import pandas as pd
from matplotlib.figure import Figure

from skycast.report.formatting import format_value, header, is_numeric, is_time

__all__ = ["Report", "ReportFigure", "Section", "Table", "slugify"]

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def slugify(text: str) -> str:
    """Lower-case ASCII identifier of a title (anchors and figure file names)."""
    slug = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")
    return slug or "section"


class Table:
    """A table of a report section, formatted for reading.

    Parameters
    ----------
    data : pandas.DataFrame or sequence of mappings
        The rows. A DataFrame's index becomes the first column unless it is a plain
        ``RangeIndex``; rows given as mappings may lack keys (shown as missing).
    columns : sequence of str or mapping, optional
        Which columns to show, in order; a mapping renames them (``{"rmse_px": "fit RMSE"}``).
        Default: every column, in order of first appearance.
    units : mapping, optional
        Unit of a column, by its key in ``data`` (``{"rmse_px": "px"}``); shown in the header
        as ``fit RMSE [px]``.
    formats : mapping, optional
        ``format`` spec of a column's numbers (``{"x0_px": ".1f"}``); default
        :func:`skycast.report.formatting.format_value`.
    caption : str, optional
        One line above the table.
    max_rows : int, optional
        Rows shown at most (default 200); the rest are counted in a line below the table.
    """

    def __init__(self, data: pd.DataFrame | Sequence[Mapping[str, Any]], *,
                 columns: Sequence[str] | Mapping[str, str] | None = None,
                 units: Mapping[str, str] | None = None,
                 formats: Mapping[str, str] | None = None,
                 caption: str | None = None, max_rows: int | None = 200) -> None:
        if isinstance(data, pd.DataFrame):
            df = data if isinstance(data.index, pd.RangeIndex) else data.reset_index()
            rows = df.to_dict("records")
            keys = [str(c) for c in df.columns]
            rows = [{str(k): v for k, v in r.items()} for r in rows]
        elif isinstance(data, Sequence) and not isinstance(data, str | bytes):
            rows = []
            keys = []
            for i, r in enumerate(data):
                if not isinstance(r, Mapping):
                    raise TypeError(f"table row {i} is a {type(r).__name__}, not a mapping")
                rows.append(dict(r))
                keys.extend(k for k in r if k not in keys)
        else:
            raise TypeError(f"a table is a DataFrame or a list of dicts, not a "
                            f"{type(data).__name__}")
        if columns is None:
            names = {k: k for k in keys}
        elif isinstance(columns, Mapping):
            names = dict(columns)
        else:
            names = {k: k for k in columns}
        unknown = [k for k in names if k not in keys]
        if rows and unknown:  # a misspelt column would otherwise show as all missing
            raise KeyError(f"table columns {unknown} are not in the data; it has {keys}")
        self.rows: list[dict[str, Any]] = rows
        self.names: dict[str, str] = names
        self.units: dict[str, str] = dict(units or {})
        self.formats: dict[str, str] = dict(formats or {})
        self.caption = caption
        self.max_rows = max_rows

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def headers(self) -> list[str]:
        """Column headers with units."""
        return [header(name, self.units.get(key)) for key, name in self.names.items()]

    def cells(self) -> list[list[tuple[str, str]]]:
        """The shown rows as ``(text, kind)`` cells, at most ``max_rows`` rows.

        ``kind`` is ``"num"`` (numbers: right-aligned), ``"time"`` (times: kept on one line) or
        ``"text"``.
        """
        shown = self.rows if self.max_rows is None else self.rows[: self.max_rows]
        out = []
        for r in shown:
            row = []
            for key in self.names:
                v = r.get(key)
                kind = "num" if is_numeric(v) else "time" if is_time(v) else "text"
                row.append((format_value(v, self.formats.get(key)), kind))
            out.append(row)
        return out

    @property
    def n_hidden(self) -> int:
        """Rows not shown because of ``max_rows``."""
        return 0 if self.max_rows is None else max(0, len(self.rows) - self.max_rows)


def _png_size(png: bytes) -> tuple[int, int]:
    """(width, height) [px] from a PNG's IHDR chunk."""
    if png[:8] != PNG_MAGIC or png[12:16] != b"IHDR":
        raise ValueError("figure bytes are not a PNG image (no PNG signature and IHDR chunk)")
    width, height = struct.unpack(">II", png[16:24])
    return int(width), int(height)


class ReportFigure:
    """A figure of a report section: PNG bytes with a caption.

    Parameters
    ----------
    image : matplotlib.figure.Figure or bytes
        A Figure (rendered to PNG here, at ``dpi``; the report keeps only the PNG) or the bytes
        of a PNG file.
    caption : str, optional
        Shown below the figure (and as its alternative text).
    name : str, optional
        File name of the figure beside the Markdown report (``previews.png``); default from the
        section title.
    dpi : float
        Resolution a Figure is rendered at [dots per inch].

    Attributes
    ----------
    png : bytes
        The PNG file.
    width_px, height_px : int
        Its size [px].
    """

    def __init__(self, image: Figure | bytes, *, caption: str | None = None,
                 name: str | None = None, dpi: float = 90.0) -> None:
        if isinstance(image, Figure):
            buf = io.BytesIO()
            image.savefig(buf, format="png", dpi=dpi)
            png = buf.getvalue()
        elif isinstance(image, bytes | bytearray | memoryview):
            png = bytes(image)
        else:
            raise TypeError(f"a figure is a matplotlib Figure or PNG bytes, not a "
                            f"{type(image).__name__}")
        self.png = png
        self.width_px, self.height_px = _png_size(png)
        self.caption = caption
        self.name = name

    def __repr__(self) -> str:
        return (f"ReportFigure({self.width_px}x{self.height_px} px, name={self.name!r}, "
                f"caption={self.caption!r})")


@dataclass
class Section:
    """One titled section: paragraphs of text, tables, figures and notes, shown in that order."""

    title: str
    text: str = ""
    tables: list[Table] = field(default_factory=list)
    figures: list[ReportFigure] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    anchor: str = ""


def _as_tables(tables: Any) -> list[Table]:
    if tables is None:
        return []
    if isinstance(tables, Table | pd.DataFrame):
        tables = [tables]
    elif (isinstance(tables, Sequence) and tables
          and all(isinstance(r, Mapping) for r in tables)):
        tables = [tables]  # one table given as a list of row dicts
    out = []
    for t in tables:
        out.append(t if isinstance(t, Table) else Table(t))
    return out


def _as_figures(figures: Any) -> list[ReportFigure]:
    if figures is None:
        return []
    if isinstance(figures, Figure | bytes | bytearray | ReportFigure):
        figures = [figures]
    return [f if isinstance(f, ReportFigure) else ReportFigure(f) for f in figures]


class Report:
    """A report built section by section, rendered as one HTML page and as Markdown.

    Parameters
    ----------
    title : str
        The page title.
    intro : str, optional
        Text below the title (same markup as a section's text).
    footer : str, optional
        One line at the end of the page (for example the code version).
    """

    def __init__(self, title: str, *, intro: str = "", footer: str = "") -> None:
        self.title = title
        self.intro = intro
        self.footer = footer
        self.sections: list[Section] = []
        self._names: set[str] = set()
        self.files: dict[str, bytes] = {}
        """Data files written beside the report (a long table's CSV), linked from its text."""

    def attach(self, name: str, data: bytes) -> str:
        """Keep ``data`` as the file ``name`` beside the report; returns the name to link."""
        if "/" in name or "\\" in name or name.startswith("."):
            raise ValueError(f"attachment name {name!r}: a plain file name")
        self.files[name] = bytes(data)
        return name

    def add_section(self, title: str, *, text: str = "",
                    tables: Table | pd.DataFrame | Iterable[Any] | None = None,
                    figures: ReportFigure | Figure | bytes | Iterable[Any] | None = None,
                    notes: str | Iterable[str] | None = None) -> Section:
        """Append a section and return it.

        Parameters
        ----------
        title : str
            Section heading (unique anchors are derived from it).
        text : str
            Paragraphs separated by blank lines; lines starting with ``- `` form a list;
            ```code``` and ``[label](href)`` are the only inline markup.
        tables
            One table or a list of tables; a table is a :class:`Table`, a DataFrame or a list
            of row dicts (wrap it in :class:`Table` for units, column names and formats).
        figures
            One figure or a list; each a :class:`ReportFigure`, a ``matplotlib.figure.Figure``
            or PNG bytes.
        notes
            One note or a list, shown after the section's content.

        Returns
        -------
        Section
            The new section (its lists may still be appended to).
        """
        anchor = base = slugify(title)
        k = 2
        while anchor in {s.anchor for s in self.sections}:
            anchor, k = f"{base}-{k}", k + 1
        notes_list = [notes] if isinstance(notes, str) else list(notes or [])
        sec = Section(title=title, text=text, tables=_as_tables(tables),
                      figures=_as_figures(figures), notes=notes_list, anchor=anchor)
        self.sections.append(sec)
        return sec

    def figure_files(self) -> dict[str, bytes]:
        """PNG bytes of every figure keyed by a unique file name (what the Markdown links)."""
        files: dict[str, bytes] = {}
        for sec in self.sections:
            for k, fig in enumerate(sec.figures, start=1):
                name = fig.name or f"{sec.anchor}-{k}.png"
                stem, dot, ext = name.rpartition(".")
                n = 2
                while name in files:
                    name, n = f"{stem}-{n}.{ext}" if dot else f"{name}-{n}", n + 1
                files[name] = fig.png
        return files

    def figure_names(self) -> list[list[str]]:
        """File names of each section's figures, in the order of :meth:`figure_files`."""
        names = iter(self.figure_files())
        return [[next(names) for _ in sec.figures] for sec in self.sections]

    def to_html(self) -> str:
        """The whole report as one self-contained HTML page (inline CSS, figures as data URIs)."""
        from skycast.report.render_html import render_html

        return render_html(self)

    def to_markdown(self, figure_dir: str = "") -> str:
        """The report as Markdown; figures link to ``figure_dir/<name>`` (see figure_files)."""
        from skycast.report.render_markdown import render_markdown

        return render_markdown(self, figure_dir=figure_dir)
