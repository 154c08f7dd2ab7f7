"""Every `vkbd …` command line in README.md and docs/*.md parses against the real command-line app.

Command lines in shell code blocks go through the app's own parsing with every command's body replaced
by a stub: the command must exist, and so must its options, with values of the right type; nothing runs.
Synopses (`[--seed S]`, `a|b`, `--x/--y`) and the inline code spans of the text (`vkbd score --users
FILE`) must name a command that exists and only options it has. ```text blocks are records of what was
run once, not instructions.
"""

import functools
import re
import shlex

import pytest
import typer
from typer.testing import CliRunner

from conftest import ROOT

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\s*$")
INLINE = re.compile(r"`(vkbd [^`]+)`")
OPTION = re.compile(r"(?<![\w-])(--?[a-zA-Z][\w-]*)")


def command_lines(path) -> list[tuple[int, str, bool]]:
    """(line number, command, in a code block) for each `vkbd` command; continuation lines (indented, or
    after a backslash) joined to it."""
    found: list[tuple[int, str, bool]] = []
    fence, open_command = None, False
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        m = FENCE.match(line.strip())
        if m:
            fence, open_command = (None if fence is not None else m[1]), False
            continue
        if fence is None:
            found += [(n, span, False) for span in INLINE.findall(line)]
        elif fence != "text":
            if re.match(r"vkbd [a-z]", line):  # not the program's output ("vkbd (16 arms ...)")
                found.append((n, line.strip(), True))
                open_command = True
            elif open_command and line[:1].isspace() and line.strip():
                found[-1] = (found[-1][0], found[-1][1].rstrip("\\ ") + " " + line.strip(), True)
            else:
                open_command = False
    return found


CASES = [pytest.param(line, block, id=f"{path.name}:{n}") for path in DOCS for n, line, block in command_lines(path)]


@pytest.fixture
def stubbed_app(monkeypatch):
    """The real `vkbd` app with every command's body replaced by a stub that records its arguments."""
    from vkbd.cli import app

    calls = []

    def stub(info):
        original = info.callback

        @functools.wraps(original)  # the same signature, so the same options
        def record(*args, **kwargs):
            calls.append((original.__name__, kwargs))

        monkeypatch.setattr(info, "callback", record)

    def walk(typer_app):
        for info in typer_app.registered_commands:
            stub(info)
        for group in typer_app.registered_groups:
            walk(group.typer_instance)

    walk(app)
    return app, calls


def leaf_command(words: list[str]):
    """The command a synopsis names (its leading words) and the words after them."""
    from vkbd.cli import app

    command = typer.main.get_command(app)
    while hasattr(command, "commands") and words and words[0] in command.commands:
        command, words = command.commands[words[0]], words[1:]
    return command, words


def test_the_docs_show_command_lines():
    assert len(CASES) > 20


@pytest.mark.parametrize("line, in_block", CASES)
def test_a_documented_command_line_parses(line, in_block, stubbed_app):
    words = line.split()[1:]
    command, rest = leaf_command(words)
    if not rest:  # a mention of a command (or a group)
        assert words, line
        return
    if not in_block or any(c in line for c in "[]|(") or "/--" in line:  # a mention or a synopsis
        assert not hasattr(command, "commands"), f"{line!r}: no such command"
        known = {name for p in command.params for name in p.opts + p.secondary_opts}
        unknown = [o for o in OPTION.findall(" ".join(rest)) if o not in known]
        assert not unknown, f"{line!r}: {command.name} has no option {', '.join(unknown)}"
        return
    app, calls = stubbed_app
    result = CliRunner().invoke(app, shlex.split(line, comments=True)[1:])
    assert result.exit_code == 0, f"{line!r}: {result.output.strip()}"
    assert calls or "--help" in line


def test_a_line_with_an_option_that_does_not_exist_fails_to_parse(stubbed_app):
    app, calls = stubbed_app
    result = CliRunner().invoke(app, ["train", "--stage", "2", "--init-from", "runs/a", "--init-actor", "p"])
    assert result.exit_code == 2 and "--init-actor" in result.output and not calls
    result = CliRunner().invoke(app, ["simulate", "--repeats", "many"])
    assert result.exit_code == 2 and not calls
    result = CliRunner().invoke(app, ["simulate", "--repeats", "2"])
    assert result.exit_code == 0 and calls[0][1]["repeats"] == 2  # parsed, and the stub stood in for the work
