"""PSHEV.DCCSClocked's blocks are PSHEV.DCCS's, rewritten by fixed rules: no hand drift.

Each leaf block of DCCSClocked (all but the top block DCCS and the package) must equal its
PSHEV.DCCS original after these rewrites, comments and blank lines aside:
* `within PSHEV.DCCS;` becomes `within PSHEV.DCCSClocked;`;
* the lines `when sample(t_first, Ts) then` and `end when;` go (the clause's equations become
  clocked equations; the original may hold no other when-clause);
* a leading `discrete` goes (a clocked variable needs none);
* `pre(` becomes `previous(`;
* a PSHEV.DCCS class that has no clocked copy (ControllerBase, the interfaces, TCRLBounds,
  ...) is named `PSHEV.DCCS.<name>` where the original names it unqualified.
The slow test in tests/test_clocked_dccs.py shows that the two controllers give the same
numbers; this one catches an edit made to one copy and not the other in the default run.
PSHEV.SensorsClocked is not covered: its blocks sample their continuous inputs explicitly
(`sample(phi)`), which no line rule derives.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

PSHEV = Path(__file__).resolve().parents[1] / "models" / "PSHEV"
SAMPLED, CLOCKED = PSHEV / "DCCS", PSHEV / "DCCSClocked"
NOT_COPIES = {"DCCS.pshev", "package.pshev"}


def code_lines(text: str) -> list[str]:
    """The lines without comments, stripped, blank ones dropped."""
    lines = (re.sub(r"//.*$", "", line).strip() for line in text.splitlines())
    return [line for line in lines if line]


def shared_names() -> list[str]:
    """PSHEV.DCCS classes the clocked blocks reuse instead of copying."""
    copied = {p.name for p in CLOCKED.glob("*.pshev")}
    return sorted(p.stem for p in SAMPLED.glob("*.pshev") if p.name not in copied)


def clocked_form(text: str, shared: list[str]) -> list[str]:
    out = []
    for line in code_lines(text):
        if line in ("when sample(t_first, Ts) then", "end when;"):
            continue
        assert not line.startswith(("when ", "elsewhen ")), f"a when-clause the rules cannot take: {line}"
        line = line.replace("within PSHEV.DCCS;", "within PSHEV.DCCSClocked;")
        line = re.sub(r"^discrete ", "", line)
        line = re.sub(r"\bpre\(", "previous(", line)
        for name in shared:
            line = re.sub(rf"(?<![.\w]){name}\b", f"PSHEV.DCCS.{name}", line)
        out.append(line)
    return out


COPIES = sorted(p.name for p in CLOCKED.glob("*.pshev") if p.name not in NOT_COPIES)


def test_every_leaf_block_has_an_original_and_the_set_is_not_empty():
    assert len(COPIES) >= 10
    assert all((SAMPLED / name).exists() for name in COPIES)


@pytest.mark.parametrize("name", COPIES)
def test_the_clocked_block_is_the_sampled_one_rewritten(name):
    import difflib

    expected = clocked_form((SAMPLED / name).read_text(), shared_names())
    actual = code_lines((CLOCKED / name).read_text())
    diff = "\n".join(difflib.unified_diff(expected, actual, "rewritten PSHEV.DCCS",
                                          "PSHEV.DCCSClocked", lineterm="", n=0))
    assert expected == actual, diff


def test_the_rules_see_an_edit_made_to_one_copy_only():
    """The check can fail: a changed gain in the original alone is a difference."""
    text = (SAMPLED / "ADFC.pshev").read_text().replace("dR = -K_R*fTI;", "dR = -2*K_R*fTI;")
    assert clocked_form(text, shared_names()) != code_lines((CLOCKED / "ADFC.pshev").read_text())
