"""The library path: Modelica's file layout, PSHEV_PATH before the bundled models, lazy reads."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pshev_dsl import libpath
from pshev_dsl import library as library_module
from pshev_dsl.diagnostics import NameLookupError, ParseError
from pshev_dsl.library import Library, bundled_models, default_paths


def write(root: Path, rel: str, text: str) -> Path:
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


@pytest.fixture
def lib_root(tmp_path):
    """Rot/ (package with a nested Interfaces package), Rot/Components/ (package folder with
    one file per class), and a single-file top-level class Solo."""
    root = tmp_path / "lib"
    write(root, "Rot/package.pshev", "package Rot\n  package Interfaces\n"
          "    connector Flange\n      Real phi;\n      flow Real tau;\n    end Flange;\n"
          "  end Interfaces;\nend Rot;\n")
    write(root, "Rot/Components/package.pshev", "within Rot;\npackage Components\n"
          "end Components;\n")
    write(root, "Rot/Components/Inertia.pshev", "within Rot.Components;\nmodel Inertia\n"
          "  parameter Real J = 1;\n  model Inner\n  end Inner;\nend Inertia;\n")
    write(root, "Rot/Components/Spring.pshev", "within Rot.Components;\nmodel Spring\n"
          "  parameter Real c = 1;\nend Spring;\n")
    write(root, "Rot/Broken.pshev", "within Rot;\nmodel Broken\n  Real x\nend Broken;\n")
    write(root, "Rot/Misnamed.pshev", "within Rot;\nmodel Other\nend Other;\n")
    write(root, "Solo.pshev", "model Solo\n  Real x;\nend Solo;\n")
    write(root, "NotAPackage/Thing.pshev", "model Thing\nend Thing;\n")  # no package.pshev
    return root


def test_file_and_folder_layouts(lib_root):
    lib = Library([lib_root])
    inertia = lib.lookup("Rot.Components.Inertia")
    assert inertia.name == "Inertia" and inertia.kind == "model"
    assert inertia.elements[0].name == "J"
    assert lib.lookup("Rot").kind == "package"
    assert lib.lookup("Rot.Components").name == "Components"
    assert lib.lookup("Solo").elements[0].name == "x"
    assert lib.lookup(".Solo") is lib.lookup("Solo")


def test_nested_classes_are_found_through_elements(lib_root):
    lib = Library([lib_root])
    flange = lib.lookup("Rot.Interfaces.Flange")
    assert flange.kind == "connector" and [e.name for e in flange.elements] == ["phi", "tau"]
    assert lib.lookup("Rot.Components.Inertia.Inner").kind == "model"


def test_unknown_names_are_none(lib_root):
    lib = Library([lib_root])
    for name in ("Nope", "Rot.Nope", "Rot.Components.Nope", "Rot.Components.Inertia.J",
                 "Solo.x", "NotAPackage", "NotAPackage.Thing", ""):
        assert lib.lookup(name) is None, name


def test_files_are_read_lazily_and_once(lib_root, monkeypatch):
    import pshev_dsl.parser as parser

    reads = []
    real = parser.parse_file
    monkeypatch.setattr(parser, "parse_file", lambda p: reads.append(Path(p).name) or real(p))
    lib = Library([lib_root])
    assert lib.files_used() == [] and reads == []
    lib.lookup("Rot.Components.Spring")
    assert reads == ["package.pshev", "package.pshev", "Spring.pshev"]
    lib.lookup("Rot.Components.Spring")
    lib.lookup("Rot.Interfaces.Flange")
    lib.lookup("Rot.Components")
    assert len(reads) == 3  # nothing read twice; Inertia.pshev never read
    assert lib.files_used() == [str(lib_root / "Rot/package.pshev"),
                                str(lib_root / "Rot/Components/package.pshev"),
                                str(lib_root / "Rot/Components/Spring.pshev")]


def test_first_root_with_a_top_level_name_owns_it(tmp_path, lib_root):
    user = tmp_path / "user"
    write(user, "Rot/package.pshev", "package Rot\n  model Mine\n  end Mine;\nend Rot;\n")
    lib = Library([user, lib_root])
    assert lib.lookup("Rot.Mine").name == "Mine"
    assert lib.lookup("Rot.Components.Inertia") is None  # packages are not merged
    assert lib.lookup("Solo") is not None  # other names still come from the later root


def test_pshev_path_is_searched_before_the_bundled_models(tmp_path, lib_root, monkeypatch):
    first, second = tmp_path / "first", tmp_path / "second"
    write(first, "Solo.pshev", "model Solo\n  Real fromFirst;\nend Solo;\n")
    write(second, "Solo.pshev", "model Solo\n  Real fromSecond;\nend Solo;\n")
    bundled = tmp_path / "bundled"
    write(bundled, "Solo.pshev", "model Solo\n  Real fromBundled;\nend Solo;\n")
    write(bundled, "OnlyBundled.pshev", "model OnlyBundled\nend OnlyBundled;\n")
    monkeypatch.setattr(libpath, "bundled_models", lambda: bundled)
    monkeypatch.setenv("PSHEV_PATH", f"{first}:{second}")
    assert default_paths() == [first, second, bundled]
    lib = Library()
    assert lib.lookup("Solo").elements[0].name == "fromFirst"
    assert lib.lookup("OnlyBundled") is not None
    monkeypatch.setenv("PSHEV_PATH", f"{second}::{first}")  # empty entries are skipped
    assert Library().lookup("Solo").elements[0].name == "fromSecond"
    monkeypatch.delenv("PSHEV_PATH")
    assert Library().lookup("Solo").elements[0].name == "fromBundled"


def test_the_bundled_models_of_this_checkout():
    bundled = bundled_models()
    assert bundled == Path(library_module.__file__).resolve().parent.parent / "models"
    assert Library().paths[-1] == bundled


def test_add_file_honours_within(tmp_path, lib_root):
    lib = Library([lib_root])
    top = write(tmp_path, "First.pshev", "model First\n  model Sub\n  end Sub;\nend First;\n"
                "model Second\nend Second;\n")
    placed = write(tmp_path, "MyEx.pshev", "within Rot.Examples;\nmodel MyEx\nend MyEx;\n")
    sd = lib.add_file(top)
    assert [c.name for c in sd.classes] == ["First", "Second"]
    lib.add_file(placed)
    assert lib.lookup("First").name == "First" and lib.lookup("Second").name == "Second"
    assert lib.lookup("First.Sub").name == "Sub"
    assert lib.lookup("Rot.Examples.MyEx").name == "MyEx"
    assert lib.lookup("MyEx") is None
    assert lib.lookup("Rot.Components.Spring") is not None  # the library is still there
    assert lib.files_used()[:2] == [str(top), str(placed)]


def test_added_files_shadow_the_library(tmp_path, lib_root):
    lib = Library([lib_root])
    lib.add_file(write(tmp_path, "Solo.pshev", "model Solo\n  Real mine;\nend Solo;\n"))
    assert lib.lookup("Solo").elements[0].name == "mine"


def test_a_file_added_and_found_on_the_path_is_parsed_once(lib_root):
    lib = Library([lib_root])
    sd = lib.add_file(lib_root / "Solo.pshev")
    assert lib.lookup("Solo") is sd.classes[0]
    assert lib.files_used() == [str(lib_root / "Solo.pshev")]


def test_syntax_errors_in_library_files_are_reported(lib_root):
    lib = Library([lib_root])
    with pytest.raises(ParseError) as e:
        lib.lookup("Rot.Broken")
    assert e.value.span.file == str(lib_root / "Rot/Broken.pshev")
    assert (e.value.span.line, "expected ';' after the declaration of 'x'") == \
        (3, e.value.message)


def test_a_file_that_defines_another_class_is_an_error(lib_root):
    with pytest.raises(NameLookupError) as e:
        Library([lib_root]).lookup("Rot.Misnamed")
    assert "should define the class 'Misnamed'" in e.value.message and "'Other'" in e.value.message


def test_children_list_without_reading_files(lib_root):
    lib = Library([lib_root])
    assert lib.children("") == ["Rot", "Solo"]
    assert lib.children("Rot") == ["Rot.Broken", "Rot.Components", "Rot.Interfaces",
                                   "Rot.Misnamed"]
    assert lib.children("Rot.Components") == ["Rot.Components.Inertia", "Rot.Components.Spring"]
    assert not any(f.endswith(("Inertia.pshev", "Spring.pshev", "Broken.pshev"))
                   for f in lib.files_used())
    assert lib.children("Rot.Components.Inertia") == ["Rot.Components.Inertia.Inner"]
    assert lib.children("Nope") == []


def test_candidates_for_did_you_mean(tmp_path, lib_root):
    lib = Library([lib_root])
    assert lib.candidates("Rot.Components.Inertai") == ["Rot.Components.Inertia"]
    assert lib.candidates("Rot.Components.inertia") == ["Rot.Components.Inertia"]
    assert lib.candidates("Rot.Components.Spr") == ["Rot.Components.Spring"]
    assert lib.candidates("Rot.Componets.Inertia") == ["Rot.Components"]
    assert lib.candidates("Sol") == ["Solo"]
    assert lib.candidates("Rot.Components.") == ["Rot.Components.Inertia",
                                                 "Rot.Components.Spring"]
    assert lib.candidates("Rot.Components.Zzz") == []
    lib.add_file(write(tmp_path, "Mine.pshev", "within Rot.Components;\nmodel Inertia2\n"
                       "end Inertia2;\n"))
    assert lib.candidates("Rot.Components.Inertai") == ["Rot.Components.Inertia",
                                                        "Rot.Components.Inertia2"]


def test_a_new_file_that_shadows_a_class_invalidates_the_cached_model(tmp_path, monkeypatch):
    """The source-level cache: PSHEV_PATH = A:B, the model uses Gains.k from B; a cached
    compile is reused while nothing changes, and a Gains.pshev added to A (searched first)
    is seen at once (the folder's listing is part of the cache entry): k = 2 -> 5."""
    import os

    from pshev_dsl import api

    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))
    a, b = tmp_path / "A", tmp_path / "B"
    a.mkdir()
    write(b, "Gains.pshev", "package Gains\n  constant Real k = 2;\nend Gains;\n")
    monkeypatch.setenv("PSHEV_PATH", os.pathsep.join([str(a), str(b)]))
    main = write(tmp_path, "main.pshev", "model Main\n  Real x(start = 1, fixed = true);\n"
                 "equation\n  der(x) = -Gains.k*x;\nend Main;\n")

    def rate():
        res = api.load(str(main)).simulate(stop=1.0, interval=0.5, progress=False)
        return -float(np.log(res["x"][-1]))

    assert rate() == pytest.approx(2, rel=1e-5)
    assert rate() == pytest.approx(2, rel=1e-5)  # the cached compile
    write(a, "Gains.pshev", "package Gains\n  constant Real k = 5;\nend Gains;\n")
    assert rate() == pytest.approx(5, rel=1e-5)
