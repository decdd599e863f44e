"""Prefect task objects made on first use, so that importing a tasks module does not import
Prefect.

Verbs that run no flow (``detect-folder``, ``characterise``, ``ingest --engine local``, ...) call
the plain functions of a tasks module; only a flow reads its ``*_task`` names. A module declares
them with :func:`lazy_tasks` and assigns the returned ``__getattr__`` (PEP 562)::

    __getattr__ = lazy_tasks(globals(), plan_detect_task=(plan_detect, {"name": "detect-plan"}))

``from skycast.tasks.detect import plan_detect_task`` then imports Prefect and wraps the
function with ``prefect.task(fn, **options)`` once; the object is cached in the module.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["lazy_tasks"]


def lazy_tasks(namespace: dict[str, Any], **tasks: tuple[Callable, dict[str, Any]]):
    """A module ``__getattr__`` that builds each named Prefect task on first access."""
    module = namespace.get("__name__", "?")

    def __getattr__(name: str):
        try:
            fn, options = tasks[name]
        except KeyError:
            raise AttributeError(f"module {module!r} has no attribute {name!r}") from None
        from prefect import task

        obj = task(fn, **options)
        namespace[name] = obj
        return obj

    return __getattr__
