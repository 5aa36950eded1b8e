"""The command line: the README's main job and its error handling."""

from __future__ import annotations

from latentctl.cli import main


def test_info(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "30.4754 kg" in out and "LF_HAA" in out and "self-collision at standing: False" in out


def test_info_anymal_c(capsys):
    assert main(["info", "--robot", "anymal_c"]) == 0
    assert "52.1348 kg" in capsys.readouterr().out


def test_unknown_robot_exits_2(capsys):
    assert main(["info", "--robot", "spot"]) == 2
    assert "unknown robot 'spot'" in capsys.readouterr().err
