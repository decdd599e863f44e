"""Prefect tasks: thin wrappers taking store URIs, site ids and time windows (never arrays)."""
