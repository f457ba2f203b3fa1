"""Bad input that the corpus under tests/errors/ cannot hold (binary files, CLI requests):
each ends in `file:line:col: error:` or `pshev: error:`, exit status 2, and no traceback."""
from __future__ import annotations

from pathlib import Path

from pshev_dsl.cli import main


def check(capsys, *argv) -> tuple[int, str, str]:
    status = main(list(argv))
    out = capsys.readouterr()
    assert "Traceback" not in out.err + out.out
    return status, out.out, out.err


def test_binary_file_is_located(tmp_path, capsys):
    path = tmp_path / "blob.pshev"
    path.write_bytes(bytes(range(256)) * 4)
    status, _, err = check(capsys, "check", str(path))
    assert status == 2
    head, quoted, caret = err.splitlines()[:3]
    assert head.endswith(":2:118: error: binary data: a .pshev file must be UTF-8 text "
                         "(invalid start byte)")
    assert quoted.isprintable() and caret.index("^") == 2 + 117
