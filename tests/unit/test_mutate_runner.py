"""The mutation runner on a toy tree: it kills a mutant its tests see, reports one they do not.

The toy package has a function the test pins (``area``) and one no test
calls (``unused``); every mutant of ``area`` must be killed, every mutant of
``unused`` must survive, and a survivor listed in the toy's
``docs/mutation.md`` must be reported as equivalent instead.
"""

import textwrap

from experiments.mutate import mutants_of, run

TOY = '''\
"""A toy module."""


def area(w, h):
    """Area of a w x h rectangle."""
    return w * h


def unused(x):
    return x + 1
'''

TOY_TEST = '''\
from toy.calc import area


def test_area():
    assert area(2.0, 3.0) == 6.0
'''


def _toy(root):
    (root / "toy").mkdir()
    (root / "toy" / "__init__.py").write_text("")
    (root / "toy" / "calc.py").write_text(TOY)
    (root / "tests").mkdir()
    (root / "tests" / "test_toy.py").write_text(TOY_TEST)


def test_mutants_of_lists_each_kind_once_per_site(tmp_path):
    _toy(tmp_path)
    found = [(m.qualname, m.kind, m.before, m.after) for m in mutants_of("toy/calc.py", tmp_path)]
    assert found == [
        ("area", "return", "return w * h", "return None"),
        ("area", "arith", "w * h", "w / h"),
        ("unused", "return", "return x + 1", "return None"),
        ("unused", "arith", "x + 1", "x - 1"),
        ("unused", "number", "x + 1", "x + 0"),
        ("unused", "number", "x + 1", "x + 2"),
    ]


def test_run_kills_the_seen_mutants_and_reports_the_unseen(tmp_path):
    _toy(tmp_path)
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "mutation.md").write_text(textwrap.dedent("""\
        - `toy/calc.py::unused::x + 1 -> x + 2` - argued equivalent for this test
        """))
    report = run(["toy/calc.py"], max_mutants=None, seed=0, jobs=2, root=tmp_path,
                 test_map={"toy/calc.py": ["tests/test_toy.py"]}, log=lambda s: None)
    r = report["modules"]["toy/calc.py"]
    outcome = {(x["qualname"], x["after"]): x["outcome"] for x in r["results"]}
    assert outcome == {
        ("area", "return None"): "killed",
        ("area", "w / h"): "killed",
        ("unused", "return None"): "survived",
        ("unused", "x - 1"): "survived",
        ("unused", "x + 0"): "survived",
        ("unused", "x + 2"): "equivalent",
    }
    assert (r["killed"], r["timeout"], r["survived"], r["equivalent"]) == (2, 0, 3, 1)
    assert r["kill_rate"] == 2 / 5
    assert len(r["survivors"]) == 3 and all(s.startswith("toy/calc.py:") for s in r["survivors"])
    # The tree itself is never written to: no mutant, no cache.
    assert (tmp_path / "toy" / "calc.py").read_text() == TOY
    assert not (tmp_path / "toy" / "__pycache__").exists()
