"""The ``skycov`` command line."""

import subprocess
import sys

import pytest

from skycov.cli import main


def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "skycov.cli", "atmosphere", "--help"], capture_output=True,
                         text=True, check=True).stdout
    assert "--profile" in out and "Examples" in out


@pytest.mark.parametrize("argv", [[], ["--version"]])
def test_top_level(argv, capsys):
    if argv == ["--version"]:
        with pytest.raises(SystemExit):
            main(argv)
    else:
        assert main(argv) == 0
    assert "skycov" in capsys.readouterr().out


