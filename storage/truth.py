"""The twin's ground truth inside an archive: find it, remove it, and read every other product
array (for the truth-removal check: a blind chain gives the same products with or without it).

Truth (:mod:`skycast.truth`): the product groups ``<site>/products/truth*`` and the sensor
variables ``<site>/sensors/<network>/*_true``.
"""

from __future__ import annotations

import numpy as np

from skycast.truth import is_truth_column, is_truth_product

__all__ = ["truth_paths", "remove_truth", "product_arrays", "product_attrs"]


def truth_paths(arc, site: str) -> list[str]:
    """Paths (below the root) of the truth groups and truth sensor variables of a site."""
    root = arc.root
    out = []
    base = f"{site}/products"
    if base in root:
        out += [f"{base}/{k}" for k, _ in sorted(root[base].groups()) if is_truth_product(k)]
    sens = f"{site}/sensors"
    if sens in root:
        for net, g in sorted(root[sens].groups()):
            out += [f"{sens}/{net}/{k}" for k, _ in sorted(g.arrays()) if is_truth_column(k)]
    return out


def remove_truth(url: str, site: str) -> list[str]:
    """Delete every truth group and truth sensor variable of ``site`` in one commit; returns
    the paths deleted. Everything else is left as it was."""
    from skycast.storage.archive import Archive

    arc = Archive(url, "a")
    paths = truth_paths(arc, site)
    if paths:
        with arc._write(f"remove the twin's truth of {site}") as root:
            for p in sorted(paths, key=lambda q: -q.count("/")):
                parent, _, name = p.rpartition("/")
                del root[parent][name]
    return paths


def product_arrays(arc, site: str) -> dict[str, np.ndarray]:
    """Every array below ``<site>/products`` whose path holds no ``truth``, ledgers aside
    (``{path below products/: values}``)."""
    base = f"{site}/products"
    root = arc.root
    out: dict[str, np.ndarray] = {}
    if base not in root:
        return out

    def walk(g, prefix: str) -> None:
        for name, a in sorted(g.arrays()):
            path = f"{prefix}{name}"
            if name == "ledger" or "truth" in path:
                continue
            out[path] = np.asarray(a[...])
        for name, sub in sorted(g.groups()):
            if "truth" not in name:
                walk(sub, f"{prefix}{name}/")

    walk(root[base], "")
    return out


def product_attrs(arc, site: str) -> dict[str, dict]:
    """The attributes of every group and array below ``<site>/products`` whose path holds no
    ``truth``, ledgers aside (``{path below products/ ('.' for products itself): attrs}``)."""
    base = f"{site}/products"
    root = arc.root
    out: dict[str, dict] = {}
    if base not in root:
        return out

    def walk(g, prefix: str) -> None:
        out[prefix.rstrip("/") or "."] = dict(g.attrs)
        for name, a in sorted(g.arrays()):
            if name != "ledger" and "truth" not in f"{prefix}{name}":
                out[f"{prefix}{name}"] = dict(a.attrs)
        for name, sub in sorted(g.groups()):
            if "truth" not in name:
                walk(sub, f"{prefix}{name}/")

    walk(root[base], "")
    return out
