"""Conventions every verb's help keeps (README "Exit codes", "Output for scripts").

Walked over every command and sub-command the ``skycast`` group lists, so that a new verb is
checked without being named here: a boolean option is a flag (``--json``, not ``--json
<bool>``: ``--json true`` would be refused), and ``--help`` rendered at 80 columns fits them.
"""

from __future__ import annotations

import click
import pytest
from typer.main import get_command
from typer.testing import CliRunner

from skycast.flows.cli import app


def _commands():
    root = get_command(app)

    def walk(cmd, path):
        yield path, cmd
        if hasattr(cmd, "list_commands"):
            ctx = click.Context(cmd)
            for name in cmd.list_commands(ctx):
                yield from walk(cmd.get_command(ctx, name), [*path, name])

    return list(walk(root, []))


COMMANDS = _commands()


def test_every_verb_is_walked():
    names = {" ".join(p) for p, _ in COMMANDS}
    assert {"forecast-folder", "evaluate-table", "nightly run", "examples copy",
            "characterise ptc", "twin generate"} <= names, sorted(names)
    assert len(names) > 35


def test_boolean_options_are_flags():
    bad = [(" ".join(path), p.opts) for path, cmd in COMMANDS for p in cmd.params
           if isinstance(p, click.Option) and isinstance(p.type, click.types.BoolParamType)
           and not p.is_flag]
    assert bad == []


@pytest.mark.parametrize("path", [p for p, _ in COMMANDS], ids=lambda p: " ".join(p) or "skycast")
def test_help_fits_80_columns_and_shows_flags_as_flags(path):
    res = CliRunner().invoke(app, [*path, "--help"], terminal_width=80, env={"COLUMNS": "80"})
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    assert max(len(ln) for ln in lines) <= 80, max(lines, key=len)
    assert "BOOLEAN" not in res.output and "<bool>" not in res.output.lower()


def test_a_value_after_a_flag_is_a_usage_error(tmp_path):
    (tmp_path / "t.csv").write_text("time_utc,horizon_s,forecast,observed,reference\n")
    res = CliRunner().invoke(app, ["evaluate-table", str(tmp_path / "t.csv"), "--json", "true"])
    assert res.exit_code == 2  # usage: an extra argument, not a value of --json
