"""The broken-model corpus: every file under tests/errors/ ends with a located, readable error.

Each file starts with `// expect: LINE:COL: fragment`. `pshev check FILE` must exit with status
2 and print `FILE:LINE:COL: error: ...fragment...`, the source line and a caret, and never a
Python traceback.
"""
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pshev_dsl.cli import main
from pshev_dsl.diagnostics import display_path

ROOT = Path(__file__).resolve().parent / "errors"
FILES = sorted(ROOT.glob("*/*.pshev"))
EXPECT = re.compile(r"//\s*expect:\s*(\d+):(\d+):\s*(.*)")


def expectation(path: Path):
    m = EXPECT.match(path.read_text(encoding="utf-8", errors="replace").splitlines()[0])
    assert m, f"{path} lacks an '// expect: LINE:COL: message' first line"
    return int(m.group(1)), int(m.group(2)), m.group(3).strip()


def test_corpus_is_large_enough():
    assert len(FILES) >= 25
    assert {p.parent.name for p in FILES} >= {"syntax", "model"}


@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_error_is_located_and_readable(path, capsys):
    line, col, fragment = expectation(path)
    status = main(["check", str(path)])
    err = capsys.readouterr().err
    assert status == 2
    assert "Traceback" not in err
    head = f"{display_path(str(path))}:{line}:{col}: error: "
    assert head in err, err
    message = err[err.index(head):].splitlines()
    assert fragment in message[0], message[0]
    assert "^" in message[2], "the caret line is missing"


def test_cli_exit_status_and_no_traceback():
    """One real process over the model corpus: exit status 2 and no traceback."""
    files = [str(p) for p in FILES if p.parent.name == "model"]
    proc = subprocess.run([sys.executable, "-m", "pshev_dsl", "check", *files],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count(": error: ") == len(files)
