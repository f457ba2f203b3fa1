"""Broken files under tests/errors/syntax: each starts with `// expect: LINE:COL: message`.

Each must give a ParseError at exactly that line and column whose message contains the text,
and whose rendering is `file:line:col: error: ...` followed by the source line and a caret.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from pshev_dsl.diagnostics import display_path

from pshev_dsl.diagnostics import ParseError
from pshev_dsl.parser import parse_file

CORPUS = Path(__file__).resolve().parent / "errors" / "syntax"
FILES = sorted(CORPUS.glob("*.pshev"))
EXPECT = re.compile(r"^// expect: (\d+):(\d+): (.+)$")


def expectation(path: Path):
    first = path.read_text(encoding="utf-8", errors="replace").splitlines()[0]
    m = EXPECT.match(first)
    assert m, f"{path.name}: the first line must be '// expect: LINE:COL: message'"
    return int(m.group(1)), int(m.group(2)), m.group(3).strip()


def test_the_corpus_is_big_enough():
    assert len(FILES) >= 12


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_syntax_error(path):
    line, col, text = expectation(path)
    with pytest.raises(ParseError) as info:
        parse_file(path)
    err = info.value
    assert text in err.message
    assert (err.span.line, err.span.col) == (line, col), err.render()
    rendered = err.render().splitlines()
    assert rendered[0] == f"{display_path(str(path))}:{line}:{col}: error: {err.message}"
    source_line = path.read_text(encoding="utf-8", errors="replace").splitlines()[line - 1]
    assert rendered[1] == "  " + source_line
    caret = rendered[2]
    assert caret.index("^") == col + 1  # two spaces of indent, then col - 1 blanks
    assert set(caret[col + 2:]) <= {"~"}


# one of each origin: the lexer, the parser tables, the AST builder, the end of the file
CLI_SAMPLES = [CORPUS / f"{n}.pshev" for n in ("unterminated_string", "missing_then",
                                              "end_name_mismatch", "unexpected_end_of_file")]


@pytest.mark.parametrize("path", CLI_SAMPLES, ids=[p.stem for p in CLI_SAMPLES])
def test_cli_check_reports_and_exits_2(path):
    line, col, text = expectation(path)
    proc = subprocess.run([sys.executable, "-m", "pshev_dsl", "check", str(path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert f"{display_path(str(path))}:{line}:{col}: error:" in proc.stderr
    assert text in proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
