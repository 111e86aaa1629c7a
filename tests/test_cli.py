"""The dispatcher and the demo: every registered command loads, the demo's steps succeed."""

import pytest

from classic.errors import ConfigError
from wheelnav import cli
from wheelnav.commands import demo


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in out


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_command_has_help(name, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([name, "--help"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("usage: wheelnav")


def test_demo_lists_its_steps(capsys, tmp_path):
    assert cli.main(["demo", "--list", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    steps = demo.demo_steps(str(tmp_path))
    for note, step in steps:
        assert f"# {note}\n$ wheelnav {' '.join(step)}" in out
    table = steps[-1][1]
    assert table[:2] == ["compare", "--summary"] and len([f for f in table if f.endswith(".jsonl")]) >= 4


def test_demo_says_clearly_when_the_stored_records_are_missing(tmp_path):
    with pytest.raises(ConfigError, match="no stored records"):
        demo.demo_steps(str(tmp_path), records=tmp_path / "none")


def test_demo_input_steps_succeed(capsys, tmp_path):
    """The route and NMEA steps on the bundled inputs (the simulator steps have their own tests)."""
    for _note, step in demo.demo_steps(str(tmp_path))[:3]:
        assert cli.main(step) == 0
    out = capsys.readouterr().out
    assert "total length 122.30 m" in out
    assert "epochs           836" in out


def test_user_mistake_is_one_line_and_exit_2(capsys, tmp_path):
    assert cli.main(["route", str(tmp_path / "missing.gpx")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wheelnav route: error:")


def test_the_cli_doc_is_the_commands_own_help():
    """docs/cli.md is regenerated from every command's --help (docs/cli_help.py); a stale copy fails."""
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("cli_help", root / "docs" / "cli_help.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (root / "docs" / "cli.md").read_text(encoding="utf-8") == mod.cli_markdown(), (
        "docs/cli.md is stale: python docs/cli_help.py > docs/cli.md"
    )
