"""Runtime defaults for flows: Prefect's temporary local server, analytics off, local Dask.

Call :func:`configure_prefect` before importing ``prefect`` anywhere in a process that runs a flow.
Scaling out means passing ``--dask-address tcp://scheduler:8786`` (an existing Dask scheduler) and
an fsspec archive URL such as ``s3://bucket/archive.zarr``; no scheduler is started by skycast
itself beyond a ``distributed.LocalCluster`` when no address is given.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path


def configure_prefect(home: str | os.PathLike | None = None) -> None:
    """Set Prefect settings for a zero-setup local run unless the user already set them.

    - no telemetry (``PREFECT_SERVER_ANALYTICS_ENABLED=false`` for the server,
      ``DO_NOT_TRACK=1`` for the client: no usage-data notice, no ``~/.prefect/.sdk_telemetry``),
    - the temporary local server when no ``PREFECT_API_URL`` is configured,
    - a project-local ``PREFECT_HOME`` so nothing is written to the user's home by default.
    """
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("DO_NOT_TRACK", "1")  # Prefect's client (SDK) telemetry and notice
    os.environ.setdefault("PREFECT_SERVER_ALLOW_EPHEMERAL_MODE", "true")
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
    os.environ.setdefault("PREFECT_SERVER_LOGGING_LEVEL", "WARNING")
    os.environ.setdefault("PREFECT_UI_ENABLED", "false")
    # the temporary server (and each Dask worker's) can take longer than Prefect's default 20 s
    # to start on a loaded machine
    os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "warning")
    os.environ.setdefault("DASK_DISTRIBUTED__LOGGING__DISTRIBUTED", "warning")
    for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.core"):
        logging.getLogger(name).setLevel(logging.WARNING)
    if home is None:
        home = Path.cwd() / ".prefect"
    os.environ.setdefault("PREFECT_HOME", str(home))


def configured_api_url() -> tuple[str | None, str]:
    """The Prefect API a deployment would be served to, found without importing Prefect.

    ``PREFECT_API_URL`` from the environment, else from the active profile of Prefect's
    profiles file (``$PREFECT_PROFILES_PATH``, else ``$PREFECT_HOME/profiles.toml``, else
    ``~/.prefect/profiles.toml``; read only, nothing is written). Returns ``(url or None,
    where it was found)``.
    """
    import tomllib

    url = os.environ.get("PREFECT_API_URL", "").strip()
    if url:
        return url, "PREFECT_API_URL"
    path = os.environ.get("PREFECT_PROFILES_PATH") or str(
        Path(os.environ.get("PREFECT_HOME") or Path.home() / ".prefect") / "profiles.toml")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError):
        return None, path
    active = os.environ.get("PREFECT_PROFILE") or data.get("active") or "ephemeral"
    prof = (data.get("profiles") or {}).get(active) or {}
    url = str(prof.get("PREFECT_API_URL") or "").strip()
    return (url or None), f"{path} (profile {active})"


def api_answers(url: str, timeout_s: float = 3.0) -> bool:
    """Whether anything answers HTTP at ``url``'s ``/health`` (any status counts: a server
    that asks for a key is there); False when nothing listens."""
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(url.rstrip("/") + "/health", timeout=timeout_s):
            return True
    except urllib.error.HTTPError:
        return True
    except (urllib.error.URLError, OSError, ValueError):
        return False


def dask_task_runner(address: str | None = None, n_workers: int | None = None,
                     memory_limit: str = "2GB"):
    """A ``prefect_dask.DaskTaskRunner`` on an existing scheduler or a local cluster.

    Parameters
    ----------
    address : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``). None starts a
        ``distributed.LocalCluster`` with one single-threaded worker per core.
    n_workers : int, optional
        Local workers (default: number of cores, at most 4).
    memory_limit : str
        Memory limit per local worker.
    """
    from prefect_dask import DaskTaskRunner

    if address:
        return DaskTaskRunner(address=address)
    n = n_workers or min(4, os.cpu_count() or 1)
    return DaskTaskRunner(
        cluster_class="distributed.LocalCluster",
        cluster_kwargs={"n_workers": n, "threads_per_worker": 1, "processes": True,
                        "memory_limit": memory_limit, "dashboard_address": None},
    )
