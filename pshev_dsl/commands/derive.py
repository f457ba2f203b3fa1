"""`pshev derive`: a closed form (e.g. a stage jerk law) over chosen knowns, from a model."""
from __future__ import annotations

import argparse
import json
import sys

from pshev_dsl import outputs
from pshev_dsl.diagnostics import UsageError

NAME = "derive"
HELP = ("derive a quantity (e.g. the jerk der(vehicle.a)) in closed form over chosen knowns "
        "from the model's equations; optionally solve it for one known")

FORMATS = ("text", "latex", "json", "pshev")

# The TCRL laws of the four mode-transition stages (seed eq 20-32, as corrected in
# docs/derive.md): (stage, function name, knowns, solve for).
D3 = "der(der(der({})))"
KNOWNS_LOCKED = ["der(MG1.tau)", "der(MG2.tau)", "der(T_f)", D3.format("ring.phi")]
KNOWNS_OPENING = KNOWNS_LOCKED + [D3.format("carrier.phi")]
KNOWNS_OPEN = ["der(MG1.tau)", "der(MG2.tau)", "der(T_f)", D3.format("MG1.phi"),
               D3.format("MG2.phi")]
STAGE_LAWS = [
    ("EVLocked", "jerkEVLocked", KNOWNS_LOCKED, None),
    ("EVLocked", "rateMG2EVLocked", KNOWNS_LOCKED, "der(MG2.tau)"),
    ("EVOpening", "jerkEVOpening", KNOWNS_OPENING, None),
    ("EVOpening", "rateMG2EVOpening", KNOWNS_OPENING, "der(MG2.tau)"),
    ("EVOpening", "rateMG1EVOpening", KNOWNS_OPENING, "der(MG1.tau)"),
    ("Motoring", "jerkMotoring", KNOWNS_OPEN, None),
    ("Motoring", "rateMG2Motoring", KNOWNS_OPEN, "der(MG2.tau)"),
    ("Motoring", "rateMG1Motoring", KNOWNS_OPEN, "der(MG1.tau)"),
    ("ECVT", "jerkECVT", KNOWNS_OPEN, None),
    ("ECVT", "rateMG2ECVT", KNOWNS_OPEN, "der(MG2.tau)"),
    ("ECVT", "rateMG1ECVT", KNOWNS_OPEN, "der(MG1.tau)"),
]
JERK = "der(vehicle.a)"
J_SET = "j_set"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", nargs="?", metavar="TARGET",
                        help="a .pshev file or a qualified class name on the library path")
    parser.add_argument("--model", help="the class to use when the file has several")
    parser.add_argument("--target", dest="expr", metavar="EXPR",
                        help="what to derive, e.g. 'der(vehicle.a)' (the jerk)")
    parser.add_argument("--known", action="append", default=[], metavar="VAR",
                        help="a quantity to keep, e.g. 'der(MG2.tau)' or "
                             "'der(der(der(ring.phi)))' (repeatable); parameters are known")
    parser.add_argument("--solve-for", metavar="KNOWN",
                        help="solve the derived relation for this known (a rate limit)")
    parser.add_argument("--given", metavar="TARGET=VALUE",
                        help="the value of the target when solving, e.g. 'der(vehicle.a)=j_set'")
    parser.add_argument("--format", choices=FORMATS, default="text")
    parser.add_argument("--name", help="function name for --format pshev")
    parser.add_argument("--out", metavar="FILE", help="write the output to FILE")
    parser.add_argument("--stage-laws", action="store_true",
                        help="write the package of the jerk and rate-limit functions of the "
                             "four PSHEV.Stages models (models/PSHEV/Stages/Laws.pshev)")


def run(args) -> int:
    if args.stage_laws:
        text = stage_laws_text()
    else:
        text = _single(args)
    if args.out:
        outputs.check_file(args.out)
        with outputs.writing(args.out), open(args.out, "w", encoding="utf-8") as f:
            f.write(text if text.endswith("\n") else text + "\n")
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        print(text)
    return 0


def _single(args) -> str:
    if not args.source:
        raise UsageError("pshev derive needs a model (a .pshev file or a class name)")
    if not args.expr:
        raise UsageError("pshev derive needs --target EXPR, e.g. --target 'der(vehicle.a)'")
    if args.name and args.format != "pshev":
        raise UsageError("--name is for --format pshev")
    result = derive_model(args.source, args.model, args.expr, args.known, args.solve_for,
                          args.given)
    return render(result, args.format, args.name)


def derive_model(source: str, model: str | None, target: str, knowns, solve_for=None,
                 given=None):
    """The Python API behind the command: load the model and derive (a Derivation)."""
    from compiler.symbolic import derive
    from pshev_dsl import api
    return derive(api.load(source, model).dae(), target, list(knowns), solve_for, given)


def render(result, fmt: str, name: str | None = None) -> str:
    from compiler.symbolic import formats
    if fmt == "latex":
        return formats.to_latex(result)
    if fmt == "json":
        return json.dumps(formats.to_json(result), indent=2)
    if fmt == "pshev":
        return formats.to_pshev(result, name)
    return formats.to_text(result)


def stage_laws(jerks: dict | None = None) -> list:
    """[(function name, Derivation)] of STAGE_LAWS (one derivation per stage; `jerks` may
    hold stage -> jerk Derivation already derived with the knowns of STAGE_LAWS)."""
    from compiler.symbolic import derive, solve_for
    from pshev_dsl import api
    jerks, out = dict(jerks or {}), []
    for stage, name, knowns, known in STAGE_LAWS:
        if stage not in jerks:
            jerks[stage] = derive(api.load(f"PSHEV.Stages.{stage}").dae(), JERK, knowns)
        d = jerks[stage]
        out.append((name, solve_for(d, known, J_SET) if known else d))
    return out


def stage_laws_text(jerks: dict | None = None) -> str:
    from compiler.symbolic.formats import pshev_package
    return pshev_package("Laws", "PSHEV.Stages", stage_laws(jerks),
                         "Jerk laws and motor torque-rate limits of the mode-transition stages "
                         "(seed eq 20-32 as corrected in docs/derive.md), derived from "
                         "PSHEV.Stages by pshev derive")
