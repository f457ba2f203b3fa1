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


def test_long_operator_chains_are_not_nesting(tmp_path):
    """`a + b + ...` with 3000 terms (a left-deep tree) flattens without recursion."""
    from pshev_dsl import api
    terms = " + ".join(f"{i}*time" for i in range(3000))
    path = tmp_path / "chain.pshev"
    path.write_text(f"model M\n  Real y;\n  Boolean b;\nequation\n  y = {terms};\n"
                    f"  b = {' or '.join(['time > 0.5'] * 3000)};\nend M;\n")
    flat = api.load(str(path)).flat()
    assert len(flat.equations) == 2
