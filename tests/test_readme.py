"""Run the shell commands that README.md shows, and require exit code 0 from each.

What is extracted, in README order:

* from every code block (fenced with backticks, or indented by four spaces): the lines that
  start with ``catjump`` or contain ``&& catjump`` / ``&& pytest`` (a leading ``$ `` prompt,
  trailing comments and backslash continuations are handled);
* from the prose (not from tables, whose commands carry placeholders such as ``CONFIG`` or
  ``DIR``): inline code spans ``catjump ...`` that act on a folder written by an earlier
  extracted command, e.g. "Then `catjump check runs/jump` re-verifies ...".  They need that
  run folder, so they run after the command that creates it.

Each line is split at ``&&``.  The ``pip install ...`` parts are **skipped** (the package is
already installed, editable, in the test environment) and so are the ``pytest`` parts (they
would run this very suite recursively); every ``catjump ...`` part is run in a subprocess with
the repository root as working directory.  Output folders are redirected into pytest's
``tmp_path``: ``--out runs/jump`` becomes ``--out <tmp>/runs/jump`` and every later argument
naming that folder (``catjump check runs/jump``, ``--warm-start runs/jump``) is rewritten the
same way, so nothing is written into the checkout.  No README command is documented as failing
on purpose, so each must exit with 0.  Files the README names inside an output folder
(``runs/jump/trajectory.csv`` ...) must exist afterwards.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: Options whose value is a folder the command writes.
OUTPUT_OPTIONS = ("--out",)
#: Timeout per command [s] (a cold jump solve takes about a minute on 2 cores).
COMMAND_TIMEOUT = 1200


@dataclass(frozen=True)
class ReadmeCommand:
    """One ``catjump`` invocation found in the README.

    Attributes
    ----------
    line : int
        1-based line number in README.md.
    text : str
        The command as written (one ``&&`` part).
    argv : tuple of str
        ``shlex`` split of ``text``, starting with ``catjump``.
    source : str
        ``"code block"`` or ``"inline"``.
    """

    line: int
    text: str
    argv: tuple[str, ...]
    source: str


@dataclass(frozen=True)
class Extracted:
    commands: tuple[ReadmeCommand, ...]
    skipped: tuple[str, ...]


def _code_block_lines(lines: list[str]) -> list[tuple[int, str]]:
    """``(line number, text)`` of the lines inside fenced or indented code blocks."""
    out: list[tuple[int, str]] = []
    fenced = False
    in_indented = False
    prev_blank = True
    for i, raw in enumerate(lines, start=1):
        stripped = raw.strip()
        if stripped.startswith("```"):
            fenced = not fenced
            in_indented = False
            prev_blank = False
            continue
        if fenced:
            out.append((i, raw))
            continue
        if raw.startswith("    ") and stripped and (prev_blank or in_indented):
            in_indented = True
            out.append((i, raw[4:]))
        elif stripped:
            in_indented = False
        prev_blank = not stripped
    return out


def _join_continuations(block: list[tuple[int, str]]) -> list[tuple[int, str]]:
    joined: list[tuple[int, str]] = []
    pending: tuple[int, str] | None = None
    for i, text in block:
        if pending is not None:
            i, text = pending[0], pending[1] + " " + text.strip()
            pending = None
        if text.rstrip().endswith("\\"):
            pending = (i, text.rstrip()[:-1])
            continue
        joined.append((i, text))
    if pending is not None:
        joined.append(pending)
    return joined


def _is_shell_line(text: str) -> bool:
    return text.startswith("catjump") or "&& catjump" in text or "&& pytest" in text


def _strip_comment(text: str) -> str:
    return re.sub(r"\s+#.*$", "", text)


def extract_commands(readme_text: str) -> Extracted:
    """The ``catjump`` commands of README.md, in order, and the parts deliberately skipped."""
    lines = readme_text.splitlines()
    commands: list[ReadmeCommand] = []
    skipped: list[str] = []
    outputs: dict[str, int] = {}  # output folder -> README line of the command writing it
    for i, text in _join_continuations(_code_block_lines(lines)):
        text = text.strip()
        if text.startswith("$ "):
            text = text[2:].strip()
        if not _is_shell_line(text):
            continue
        for part in (" ".join(p.split()) for p in _strip_comment(text).split("&&")):
            if part.startswith("catjump"):
                argv = tuple(shlex.split(part))
                commands.append(ReadmeCommand(i, part, argv, "code block"))
                for k, a in enumerate(argv[:-1]):
                    if a in OUTPUT_OPTIONS:
                        outputs.setdefault(argv[k + 1].rstrip("/"), i)
            elif part:
                skipped.append(part)
    # inline follow-ups in the prose that use an output folder written earlier in the README
    in_fence = False
    inline: list[ReadmeCommand] = []
    for i, raw in enumerate(lines, start=1):
        if raw.strip().startswith("```"):
            in_fence = not in_fence
            continue
        if in_fence or raw.startswith("    ") or raw.lstrip().startswith("|"):
            continue
        for span in re.findall(r"`([^`]+)`", raw):
            if not span.startswith("catjump "):
                continue
            argv = tuple(shlex.split(span))
            if any(outputs.get(a.rstrip("/"), i) < i for a in argv[1:]):
                inline.append(ReadmeCommand(i, span, argv, "inline"))
    merged = sorted(commands + inline, key=lambda c: c.line)
    return Extracted(tuple(merged), tuple(skipped))


def named_output_files(readme_text: str, out_dir: str) -> list[str]:
    """Inline code spans ``<out_dir>/<file>`` of the README (files it says are written)."""
    prefix = out_dir.rstrip("/") + "/"
    spans = re.findall(r"`([^`\s]+)`", readme_text)
    return sorted({s for s in spans if s.startswith(prefix) and len(s) > len(prefix)})


def rewrite(argv: tuple[str, ...], outputs: set[str], tmp: Path) -> list[str]:
    """Redirect output folders (and later references to them) into ``tmp``."""
    out: list[str] = []
    for k, a in enumerate(argv):
        if k > 0 and argv[k - 1] in OUTPUT_OPTIONS:
            outputs.add(a.rstrip("/"))
        if k > 0 and not Path(a).is_absolute() and (
                a.rstrip("/") in outputs or any(a.startswith(o + "/") for o in outputs)):
            out.append(str(tmp / a))
        else:
            out.append(a)
    return out


def _catjump_executable() -> list[str]:
    exe = shutil.which("catjump")
    return [exe] if exe else [sys.executable, "-m", "catjump_opt.cli"]


# ------------------------------------------------------------------------------- tests
def test_parser_on_a_synthetic_readme():
    text = "\n".join([
        "Intro", "", "    pip install -e . && catjump solve a.toml --out runs/x", "",
        "Then `catjump check runs/x` checks it; `catjump bench` is unrelated.",
        "Before: `catjump check runs/p` (runs/p is only written further down).",
        "| `catjump solve CONFIG --out DIR` | table |", "",
        "```bash", "$ catjump paper air \\", "    --out runs/p  # figures", "```", "",
        "    pip install -e \".[test]\" && pytest", "",
        "- a list item", "    catjump not-a-code-block-after-text",
    ])
    ex = extract_commands(text)
    assert [c.text for c in ex.commands] == ["catjump solve a.toml --out runs/x",
                                             "catjump check runs/x",
                                             "catjump paper air --out runs/p"]
    assert [c.source for c in ex.commands] == ["code block", "inline", "code block"]
    assert ex.skipped == ("pip install -e .", "pip install -e \".[test]\"", "pytest")
    outs: set[str] = set()
    tmp = Path("/tmp/t")
    assert rewrite(ex.commands[0].argv, outs, tmp)[-1] == "/tmp/t/runs/x"
    assert rewrite(ex.commands[1].argv, outs, tmp) == ["catjump", "check", "/tmp/t/runs/x"]
    assert rewrite(("catjump", "solve", "a.toml", "--warm-start", "runs/x/"), outs,
                   tmp)[-1] == "/tmp/t/runs/x"
    assert named_output_files("writes `runs/x/a.csv` and `runs/x/b.png`, `runs/y/c`",
                              "runs/x") == ["runs/x/a.csv", "runs/x/b.png"]


def test_readme_shows_commands():
    ex = extract_commands(README.read_text(encoding="utf-8"))
    assert ex.commands, "README.md shows no catjump command in a code block"
    assert any(c.argv[:2] == ("catjump", "solve") for c in ex.commands)


@pytest.mark.slow
def test_readme_commands_exit_zero(tmp_path: Path):
    text = README.read_text(encoding="utf-8")
    ex = extract_commands(text)
    (tmp_path / "tmp").mkdir()
    env = dict(os.environ, MPLBACKEND="Agg", TMPDIR=str(tmp_path / "tmp"))
    outputs: set[str] = set()
    before = {p.name for p in ROOT.iterdir()}
    for cmd in ex.commands:
        argv = rewrite(cmd.argv, outputs, tmp_path)
        proc = subprocess.run(_catjump_executable() + argv[1:], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=COMMAND_TIMEOUT)
        assert proc.returncode == 0, (
            f"README.md line {cmd.line}: `{cmd.text}` (run as {argv}) exited with "
            f"{proc.returncode}\n--- stdout (tail)\n{proc.stdout[-3000:]}\n"
            f"--- stderr (tail)\n{proc.stderr[-3000:]}")
    for out in sorted(outputs):
        assert (tmp_path / out).is_dir(), f"{out}: not created"
        for name in named_output_files(text, out):
            assert (tmp_path / name).is_file(), f"README.md names {name}, which was not written"
    created = {p.name for p in ROOT.iterdir()} - before
    leaked = sorted(n for n in created if any(o.split("/")[0] == n for o in outputs))
    assert not leaked, f"README commands wrote into the checkout: {leaked}"
