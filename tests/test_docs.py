"""The examples of README.md and every docs/*.md page run, as written.

Conventions (also stated in the README's "Examples are tests"):

- a fenced block tagged ``python`` is executed; the blocks of one page run in order in one
  namespace;
- a line ``$ visloc ...`` in any fenced block, and a ``visloc ...`` line in a block tagged
  ``bash``, ``sh`` or ``shell``, is a command: it is run (in-process, through
  :func:`visloc.cli.main`) and must exit 0; when the lines shown after it include
  ``visloc CMD: error: ...``, it must exit 2 and print exactly that line on stderr; when
  they include ``(exit status N)``, it must exit ``N``.
  Other commands of such lines (``pip install``, ``python -m pytest``) are not run;
- a fenced block whose tag line names a file (```` ```json file=office.json ````) is written
  to that file before the page's later examples run;
- each page runs in a fresh temporary directory, so files are made by the page's own
  earlier examples (``visloc env export``, a ``file=`` block);
- other ``visloc ...`` lines (usage synopses in untagged or ``text`` blocks) and inline
  ```visloc ...``` spans are not run, but every ``--option`` they name must exist.

A few examples are full-size on purpose (the paper's whole sweep, the full benchmark); they
run with the reduced sizes of :data:`SUBSTITUTIONS`, which the docs state where they show
them. Every other command runs exactly as written.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from visloc.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: Full-size examples and the command the tests run instead (same command, smaller sizes).
SUBSTITUTIONS: dict[str, str] = {
    "visloc table": "visloc table --envs E1 --robots 2,3 --seeds 1 --steps 10 --jobs 1",
    "visloc bench": "visloc bench --envs E1 --robots 3 --states 1 --repeat 1 --warmup 2 "
                    "--reference-states 1",
}

_COMMAND_TAGS = {"bash", "sh", "shell"}


@dataclass
class Block:
    tag: str
    attrs: dict[str, str]
    lines: list[str]
    line: int  #: 1-based line of the opening fence


@dataclass
class Page:
    path: Path
    blocks: list[Block] = field(default_factory=list)
    prose: list[tuple[int, str]] = field(default_factory=list)  #: (line, text) outside blocks


def parse(path: Path) -> Page:
    page = Page(path)
    block: Block | None = None
    fence = ""
    for n, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        # CommonMark fences: 3+ backticks, indented at most 3 spaces, no backtick in the info
        opening = re.match(r"^ {0,3}(`{3,})([^`]*)$", raw)
        if block is None and opening:
            fence = opening.group(1)
            info = opening.group(2).split()
            attrs = dict(a.split("=", 1) for a in info[1:] if "=" in a)
            block = Block(info[0] if info else "", attrs, [], n)
            continue
        if block is not None and re.match(rf"^ {{0,3}}{fence}`*\s*$", raw):
            page.blocks.append(block)
            block = None
            continue
        if block is not None:
            block.lines.append(raw)
        else:
            page.prose.append((n, raw))
    assert block is None, f"{path.name}: unclosed code block at line {block.line}"
    return page


@dataclass
class Command:
    text: str  #: the visloc command as written
    expect_error: list[str]  #: ``visloc CMD: error: ...`` lines shown after it
    where: str
    exit_code: int = 0  #: the exit status shown after it as ``(exit status N)``, else 0


def _joined(lines: list[str]) -> list[str]:
    """Lines with backslash continuations joined."""
    out: list[str] = []
    for line in lines:
        if out and out[-1].endswith("\\"):
            out[-1] = out[-1][:-1] + " " + line.strip()
        else:
            out.append(line)
    return out


def _visloc_parts(line: str) -> list[str]:
    """The visloc commands of a shell line (``a && visloc run  # comment``)."""
    words = shlex.split(line, comments=True)
    parts, cur = [], []
    for w in [*words, "&&"]:
        if w in ("&&", ";", "||"):
            if cur:
                parts.append(cur)
            cur = []
        else:
            cur.append(w)
    out = []
    for p in parts:
        if p[:3] == ["python", "-m", "visloc"]:
            p = ["visloc", *p[3:]]
        if p and p[0] == "visloc":
            out.append(shlex.join(p))
    return out


def commands(page: Page) -> list[tuple[Block, list[Command]]]:
    """Per block, the commands it runs (in order)."""
    result = []
    for b in page.blocks:
        cmds: list[Command] = []
        lines = _joined(b.lines)
        for i, line in enumerate(lines):
            s = line.strip()
            if s.startswith("$ "):
                shown = []
                for after in lines[i + 1:]:
                    if after.strip().startswith("$ "):
                        break
                    shown.append(after.strip())
                errors = [x for x in shown if re.match(r"visloc [\w -]+: error: ", x)]
                codes = [int(m.group(1)) for x in shown
                         if (m := re.match(r"\(exit status (\d+)\)$", x))]
                for c in _visloc_parts(s[2:]):
                    cmds.append(Command(c, errors, f"{page.path.name}:{b.line + i + 1}",
                                        codes[0] if codes else 0))
            elif b.tag in _COMMAND_TAGS and not s.startswith("#"):
                for c in _visloc_parts(s):
                    cmds.append(Command(c, [], f"{page.path.name}:{b.line + i + 1}"))
        result.append((b, cmds))
    return result


def _subparsers(parser):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            return action.choices
    return {}


def _options_exist(text: str, where: str) -> list[str]:
    """Problems with the ``--options`` of a synopsis or inline ``visloc ...`` text."""
    parser = build_parser()
    words = text.split()[1:]
    name = ["visloc"]
    while words and words[0] in _subparsers(parser):
        parser = _subparsers(parser)[words[0]]
        name.append(words.pop(0))
    known = {o for a in parser._actions for o in a.option_strings}
    bad = []
    for opt in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", " ".join(words)):
        if opt not in known:
            bad.append(f"{where}: `{' '.join(name)}` has no option {opt}")
    return bad


def _is_message(text: str) -> bool:
    """``visloc table: error: ...``, ``visloc run: interrupted``: output, not a command."""
    return re.match(r"visloc( [\w-]+)*:", text) is not None


def _written_commands(page: Page) -> list[tuple[str, str]]:
    """Non-executed visloc lines: synopses in untagged/text blocks and inline code."""
    out = []
    for b in page.blocks:
        if b.tag in _COMMAND_TAGS or b.tag == "python":
            continue
        for i, line in enumerate(b.lines):
            s = line.strip()
            if s.startswith("visloc ") and not _is_message(s):
                out.append((s, f"{page.path.name}:{b.line + i + 1}"))
    for n, text in page.prose:
        for span in re.findall(r"`(visloc [^`]+)`", text):
            if not _is_message(span):
                out.append((span, f"{page.path.name}:{n}"))
    return out


@pytest.mark.parametrize("path", PAGES, ids=[p.name for p in PAGES])
def test_examples_run(path, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    page = parse(path)
    namespace: dict = {"__name__": "__docs__"}
    for block, cmds in commands(page):
        if "file" in block.attrs:
            (tmp_path / block.attrs["file"]).write_text("\n".join(block.lines) + "\n")
        if block.tag == "python":
            code = compile("\n".join(block.lines), f"{path.name}:{block.line}", "exec")
            exec(code, namespace)
            capsys.readouterr()
        for c in cmds:
            text = SUBSTITUTIONS.get(c.text, c.text)
            try:
                rc = main(shlex.split(text)[1:])
            except SystemExit as exc:  # argparse's own errors (usage, then one line)
                rc = exc.code
            out = capsys.readouterr()
            if c.expect_error:
                assert rc == 2, f"{c.where}: `{c.text}` should fail as shown, exit {rc}"
                got = out.err.strip().splitlines()
                for line in c.expect_error:
                    assert line in got, f"{c.where}: `{c.text}` printed {got}, not {line!r}"
            else:
                assert rc == c.exit_code, f"{c.where}: `{c.text}` exited {rc}:\n{out.err}"


@pytest.mark.parametrize("path", PAGES, ids=[p.name for p in PAGES])
def test_written_options_exist(path):
    bad = []
    for text, where in _written_commands(parse(path)):
        bad += _options_exist(text, where)
    assert not bad, "\n".join(bad)


def test_every_page_is_checked():
    names = {p.name for p in PAGES}
    assert {"README.md", "cli.md", "environments.md", "figures.md", "table.md",
            "bench.md"} <= names
    for key in SUBSTITUTIONS:  # each substitution is for an example that exists
        shown = {c.text for p in PAGES for _, cs in commands(parse(p)) for c in cs}
        assert key in shown, f"SUBSTITUTIONS[{key!r}]: no such example in the docs"
