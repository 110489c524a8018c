"""The project's foundation: the CLI registry, the README/CI contract and the backbone State container."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from lanav.backbones.state import State
from lanav.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parents[1]


def test_cli_help_lists_every_written_command():
    out = subprocess.run([sys.executable, "-m", "lanav", "--help"], capture_output=True, text=True, check=True).stdout
    parser = build_parser()
    names = parser._subparsers._group_actions[0].choices.keys()  # type: ignore[union-attr]
    assert set(names) <= set(COMMANDS)
    for name in names:
        assert name in out


def test_ci_runs_the_readme_test_command():
    """.ci/run must run exactly the README's test command; extract it the way .ci/run does."""
    readme = (ROOT / "README.md").read_text()
    lines = readme.splitlines()
    i = lines.index("<!-- ci:test -->")
    assert lines[i + 1].startswith("```")
    cmd = lines[i + 2]
    assert "pytest" in cmd and "torch==2.13.0" in cmd
    script = (ROOT / ".ci" / "run").read_text()
    assert "ci:test" in script
    awk = subprocess.run(
        ["bash", "-c", "awk '/<!-- ci:test -->/{f=1; next} f && /^```/{if (started) exit; started=1; next} f && started && NF {print; exit}' README.md"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout.strip()
    assert awk == cmd


def _state(b=4):
    return State("x", {"S": torch.arange(b * 6, dtype=torch.float64).view(b, 2, 3), "n": torch.arange(b)})


def test_state_rows_roundtrip():
    s = _state()
    assert s.batch_size == 4
    sub = s[torch.tensor([2, 0])]
    assert sub.batch_size == 2 and torch.equal(sub.get("n"), torch.tensor([2, 0]))
    s2 = s.clone()
    s2[1] = s[3]
    assert torch.equal(s2.get("S")[1], s.get("S")[3]) and torch.equal(s2.get("S")[0], s.get("S")[0])
    m = torch.tensor([True, False, True, False])
    w = s.where_rows(m, s.map(torch.zeros_like))
    assert torch.all(w.get("S")[0] == 0) and torch.equal(w.get("S")[1], s.get("S")[1])
    cat = State.cat([s[0:2], s[2:4]])
    assert torch.equal(cat.get("S"), s.get("S"))
    assert torch.equal(State.from_state_dict(s.state_dict()).get("S"), s.get("S"))
    assert s.to(dtype=torch.float32).get("n").dtype == torch.int64


def test_state_validation_errors():
    s = _state()
    with pytest.raises(ValueError, match="backbone 'x'"):
        s.validate("y", 4)
    with pytest.raises(ValueError, match="batch size 4, expected 3"):
        s.validate("x", 3)
    with pytest.raises(ValueError, match="kinds differ"):
        s.where_rows(torch.ones(4, dtype=torch.bool), State("y", dict(s.tensors)))
