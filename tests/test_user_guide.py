"""docs/user-guide.md and the README quick tour: their examples run, their command lines parse;
every command has --help and rejects a bad argument with one line and exit code 2."""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path

import pytest

from mobman.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "user-guide.md"
README = ROOT / "README.md"


def blocks(path: Path, lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", path.read_text(), flags=re.S | re.M)


def command_lines(path: Path) -> list[str]:
    lines = []
    for block in blocks(path, "bash"):
        for line in block.splitlines():
            line = line.strip()
            if line.startswith("mobman "):
                lines.append(line)
    return lines


def leaf_commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [prefix]
    for name, sub in subs[0].choices.items():
        out += leaf_commands(sub, prefix + (name,))
    return out


LEAVES = leaf_commands(build_parser())


def test_guide_python_examples_run(tmp_path, monkeypatch, capsys):
    code = blocks(GUIDE, "python")
    assert len(code) >= 5
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "user_guide"}
    for i, block in enumerate(code):
        try:
            exec(compile(block, f"user-guide.md python block {i + 1}", "exec"), namespace)
        except Exception as exc:  # pragma: no cover - the message is the point
            pytest.fail(f"user-guide.md python block {i + 1} failed: {type(exc).__name__}: {exc}\n{block}")
    assert (tmp_path / "out" / "case1-short" / "report.html").is_file()
    assert (tmp_path / "out" / "cmp" / "comparison.md").is_file()


def test_readme_python_example_runs(tmp_path, monkeypatch):
    code = blocks(README, "python")
    assert len(code) == 1
    monkeypatch.chdir(tmp_path)
    exec(compile(code[0], "README.md python block", "exec"), {"__name__": "readme"})
    assert (tmp_path / "out" / "short" / "result.npz").is_file()


@pytest.mark.parametrize("path", [GUIDE, README], ids=lambda p: p.name)
def test_documented_command_lines_parse(path):
    lines = command_lines(path)
    assert lines
    for line in lines:
        argv = shlex.split(line, comments=True)[1:]
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:  # pragma: no cover
            pytest.fail(f"{path.name}: `{line}` does not parse (exit {exc.code})")
        assert callable(args.func), line


GUIDE_COMMANDS = ["list", "run", "report", "view", "animate", "compare", "sweep", "export csv", "export mat", "export parquet",
                  "export urdf", "export mjcf", "model show"]


def test_every_command_is_in_the_guide():
    lines = command_lines(GUIDE)
    for cmd in GUIDE_COMMANDS:
        assert any(ln == f"mobman {cmd}" or ln.startswith(f"mobman {cmd} ") for ln in lines), cmd
        assert tuple(cmd.split()) in LEAVES, cmd


def test_readme_figure_is_small_and_present():
    text = README.read_text()
    figs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert figs == ["docs/img/case1-tour.png"]
    size = (ROOT / figs[0]).stat().st_size
    assert 5_000 < size < 300_000


def test_guide_has_the_m4_table():
    text = GUIDE.read_text()
    assert "M4_TABLE" not in text and "M4_ANALYSIS" not in text
    assert "| adaptive, p_hat(0) = 0 |" in text and "| model-based (known parameters), +30 % |" in text


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert re.fullmatch(r"mobman \d+\.\d+\.\d+\S*\n", capsys.readouterr().out)


@pytest.mark.parametrize("leaf", LEAVES, ids=" ".join)
def test_every_command_has_help(leaf, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*leaf, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: mobman " + " ".join(leaf))


@pytest.mark.parametrize("leaf", LEAVES, ids=" ".join)
def test_every_command_rejects_an_unknown_option(leaf, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*leaf, "--no-such-option"])
    assert exc.value.code == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("mobman: error:"), err
