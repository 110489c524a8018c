"""``lanav``'s top level: user errors are one line on stderr with exit 2; ``--debug`` shows the traceback."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lanav import cli
from lanav.config import ConfigError

SRC = Path(__file__).resolve().parents[1] / "src"


def one_error_line(capsys, command: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"lanav {command}: error: ") and "Traceback" not in err[0], err[0]
    return err[0]


def test_a_mistyped_config_key_is_one_line_naming_the_key(capsys):
    assert cli.main(["train", "--preset", "tiny", "model.bogus=1"]) == 2
    line = one_error_line(capsys, "train")
    assert "unknown config key 'model.bogus'" in line and "--debug" in line


def test_a_missing_preset_file_is_one_line_naming_the_path(capsys, tmp_path):
    assert cli.main(["train", "--preset", str(tmp_path / "none.yaml")]) == 2
    assert "none.yaml" in one_error_line(capsys, "train")


def test_resume_without_a_checkpoint_is_one_line(capsys, tmp_path):
    assert cli.main(["train", "--preset", "tiny", "--resume", "--out", str(tmp_path / "run"), "--no-final-eval"]) == 2
    assert "no checkpoint to resume" in one_error_line(capsys, "train")


def test_a_message_given_to_system_exit_is_a_user_error(capsys, tmp_path):
    assert cli.main(["sim", "check", "--episodes", "0", "--root", str(tmp_path)]) == 2
    assert "--episodes must be >= 1, got 0" in one_error_line(capsys, "sim")


def fake_command(monkeypatch, error: BaseException):
    def main(args):
        raise error

    real = cli.build_parser

    def build_parser():
        parser = real()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub.add_parser("boom").set_defaults(_main=main)
        return parser

    monkeypatch.setattr(cli, "build_parser", build_parser)


def test_debug_shows_the_traceback(monkeypatch):
    fake_command(monkeypatch, ConfigError("config key 'x' expects an int, got 'a'"))
    assert cli.main(["boom"]) == 2
    with pytest.raises(ConfigError, match="expects an int"):
        cli.main(["--debug", "boom"])


def test_a_bug_is_not_hidden_as_a_user_error(monkeypatch, capsys):
    fake_command(monkeypatch, RuntimeError("a bug"))
    with pytest.raises(RuntimeError, match="a bug"):
        cli.main(["boom"])


def test_a_multi_line_message_becomes_one_line(monkeypatch, capsys):
    fake_command(monkeypatch, FileNotFoundError("first\nsecond"))
    assert cli.main(["boom"]) == 2
    assert one_error_line(capsys, "boom").startswith("lanav boom: error: first second")


def test_the_installed_entry_point_exits_2_with_one_line(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(SRC), LANAV_CACHE=str(tmp_path))
    r = subprocess.run([sys.executable, "-m", "lanav", "train", "--preset", "tiny", "model.bogus=1"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "model.bogus" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_a_missing_optional_package_is_one_line_naming_its_install(monkeypatch, capsys):
    fake_command(monkeypatch, ModuleNotFoundError("No module named 'habitat'", name="habitat"))
    assert cli.main(["boom"]) == 2
    line = one_error_line(capsys, "boom")
    assert line.startswith("lanav boom: error: this needs habitat-lab, the habitat extra: pip install -e \".[habitat]\"")
    assert "module 'habitat' is not installed" in line


def test_a_missing_submodule_of_an_optional_package_names_the_package(monkeypatch, capsys):
    fake_command(monkeypatch, ModuleNotFoundError("No module named 'habitat_baselines.rl'", name="habitat_baselines.rl"))
    assert cli.main(["boom"]) == 2
    assert "habitat-baselines: pip install --no-deps" in one_error_line(capsys, "boom")


def test_any_other_missing_module_is_a_bug(monkeypatch):
    fake_command(monkeypatch, ModuleNotFoundError("No module named 'nosuchthing'", name="nosuchthing"))
    with pytest.raises(ModuleNotFoundError, match="nosuchthing"):
        cli.main(["boom"])
