"""Prefect flows and the ``skycast`` command line. Composition only: no science here."""
