"""The command line: help, version, exit codes for bad configs and missing runs."""

import pytest

from catjump_opt import __version__
from catjump_opt.cli import main


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert __version__ in capsys.readouterr().out


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for cmd in ("solve", "check"):
        assert cmd in out


def test_bad_config_exits_2_naming_the_key(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[limits]\ntau_max = -1\n[[phases]]\nname = "a"\ncontact = "R:floor"\n'
                   'duration = {min = 0.1, max = 0.2}\n')
    assert main(["solve", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert "limits.tau_max" in capsys.readouterr().err


def test_check_missing_run_exits_1(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nothing")]) == 1
    assert "not a directory" in capsys.readouterr().err
