"""Every command the documentation shows parses with the real command line: the ``alfredfc`` lines of the shell
blocks and the inline ``alfredfc ...`` spans of README.md, docs/*.md and CONTRIBUTING.md (``torchrun ... -m
alfredfc.cli`` included), the ``python bench/...`` and ``bash .ci/...`` scripts they name exist, and every Python
block compiles. A renamed flag or command fails here, not in a user's shell."""

from __future__ import annotations

import argparse
import re
import shlex

import pytest
from helpers import REPO

from alfredfc.cli import build_parser

PAGES = sorted([REPO / "README.md", REPO / "CONTRIBUTING.md", *(REPO / "docs").glob("*.md")])
FENCE = re.compile(r"^\s*```(\w*)\s*$")
INLINE = re.compile(r"`((?:alfredfc|python3?|bash|torchrun) [^`]+)`")


def _blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced block, indented ones (inside list items) included."""
    blocks, language, lines = [], None, []
    for line in text.splitlines():
        fence = FENCE.match(line)
        if fence and language is None:
            language, lines = fence.group(1), []
        elif fence:
            blocks.append((language, "\n".join(lines)))
            language = None
        elif language is not None:
            lines.append(line)
    assert language is None, "an unclosed code block"
    return blocks


def _shell_commands(body: str) -> list[list[str]]:
    """The commands of a shell block: continuation lines and multi-line quotes joined, comments dropped, one argv
    per command (after a leading ``cd DIR &&``)."""
    commands, pending = [], ""
    for line in body.replace("\\\n", " ").splitlines():
        pending = f"{pending}\n{line}" if pending else line
        try:
            words = shlex.split(pending, comments=True)
        except ValueError:  # a quote that closes on a later line
            continue
        pending = ""
        if words and words[0] == "cd" and "&&" in words:
            words = words[words.index("&&") + 1 :]
        if words:
            commands.append(words)
    assert not pending, f"an unclosed quote in: {pending}"
    return commands


def _alfredfc_argv(words: list[str]) -> list[str] | None:
    """The alfredfc arguments of one command, or None when it runs something else."""
    if words[0] == "alfredfc":
        return words[1:]
    if "-m" in words and words[words.index("-m") + 1 : words.index("-m") + 2] == ["alfredfc.cli"]:
        return words[words.index("-m") + 2 :]
    return None


def _documented() -> list[tuple[str, list[str], bool]]:
    """(page, argv, inline) of every command the pages show."""
    found = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        name = page.relative_to(REPO).as_posix()
        for language, body in _blocks(text):
            if language in ("bash", "sh"):
                found += [(name, words, False) for words in _shell_commands(body)]
        found += [(name, shlex.split(span), True) for span in INLINE.findall(text)]
    return found


def _subcommands(parser) -> dict:
    """A parser's sub-command parsers by name (empty when it has none)."""
    actions = [action for action in parser._actions if isinstance(action, argparse._SubParsersAction)]
    return dict(actions[0].choices) if actions else {}


def _names_a_command(argv: list[str]) -> bool:
    """An inline span such as `alfredfc build` or `alfredfc detector eval` names a command, not a command line."""
    parser = build_parser()
    for word in argv:
        parser = _subcommands(parser).get(word)
        if parser is None:
            return False
    return True


COMMANDS = _documented()
ALFREDFC = [(page, argv, inline) for page, words, inline in COMMANDS if (argv := _alfredfc_argv(words)) is not None]


def test_the_pages_show_commands():
    assert {page for page, _, _ in ALFREDFC} >= {"README.md", "docs/building.md", "docs/training.md"}
    assert len(ALFREDFC) > 40


@pytest.mark.parametrize(("page", "argv", "inline"), ALFREDFC, ids=[f"{p}: {' '.join(a)[:60]}" for p, a, _ in ALFREDFC])
def test_every_alfredfc_command_parses(page, argv, inline, capsys):
    if inline and _names_a_command(argv):
        return
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as error:
        if error.code == 0 and argv[-1] in ("--help", "--version"):
            return
        pytest.fail(f"{page}: `alfredfc {' '.join(argv)}` does not parse: {capsys.readouterr().err.strip()} ({error})")
    assert args.command == argv[0]


def test_every_script_the_pages_run_exists():
    scripts = {
        (page, word)
        for page, words, _ in COMMANDS
        for word in words[1:2]
        if words[0] in ("python", "python3", "bash") and word.startswith(("bench/", ".ci/"))
    }
    assert scripts, "the pages name no bench/ or .ci/ script"
    assert [(page, script) for page, script in sorted(scripts) if not (REPO / script).is_file()] == []


def test_every_python_block_compiles():
    blocks = [
        (page, body)
        for page in PAGES
        for language, body in _blocks(page.read_text(encoding="utf-8"))
        if language == "python"
    ]
    assert blocks
    for page, body in blocks:
        compile(body, str(page), "exec")


def test_every_relative_link_resolves():
    link = re.compile(r"\]\(([^)#:]+)(?:#[^)]*)?\)")
    missing = [
        (page.name, target)
        for page in PAGES
        for target in link.findall(page.read_text(encoding="utf-8"))
        if not (page.parent / target).exists()
    ]
    assert missing == []


def test_the_readme_is_short():
    lines = (REPO / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines: move detail to docs/"
