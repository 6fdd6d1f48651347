"""The committed report is what the code produces: a quick experiment rerun agrees with reports/.

The rerun goes through the command line, as `radiometry report --quick` does, so the numpy dispatch
setting of radiometry.cpu_dispatch is in force, and it is compared with the committed results.json
within the bound that file states (experiments.reproducibility): bit-identical on this machine class,
within rtol/atol where another C library rounds its transcendental functions differently.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

from experiments.reproducibility import ATOL, RTOL, compare, compare_records

ROOT = Path(__file__).resolve().parents[2]
NAME = "ambient-vs-hemisphere"  # renders, shadow rays, dome sampling, probes: about 15 s quick


def test_quick_rerun_reproduces_the_committed_results(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for var in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE"):  # the command line's own settings apply
        env.pop(var, None)
    cli = [sys.executable, "-c", "import sys; from radiometry.cli import main; sys.exit(main(sys.argv[1:]))"]
    subprocess.run([*cli, "run", NAME, "--quick", "--out", str(tmp_path)], check=True, env=env,
                   capture_output=True, timeout=300)
    fresh = json.loads((tmp_path / NAME / "results.json").read_text(encoding="utf-8"))
    committed = json.loads((ROOT / "reports" / NAME / "results.json").read_text(encoding="utf-8"))
    diffs = compare_records(fresh, committed)
    assert not diffs, "\n".join(diffs[:20])


def test_compare_allows_the_stated_bound_and_nothing_more():
    base = {"a": 1.0, "b": [0.0, 2.5], "n": 3, "s": "x", "t": True}
    assert compare(dict(base), base) == []
    # 1 + 1e-13 is within rtol 1e-12; 1 + 1e-11 is not.
    assert compare({**base, "a": 1.0 + 1e-13}, base) == []
    assert compare({**base, "a": 1.0 + 1e-11}, base) == [f"/a: {1.0 + 1e-11!r}, committed 1.0"]
    # A rounding-level value may move by ATOL in absolute terms, not by 10 ATOL.
    assert compare({**base, "b": [0.5 * ATOL, 2.5]}, base) == []
    assert compare({**base, "b": [10 * ATOL, 2.5]}, base) == [f"/b[0]: {10 * ATOL!r}, committed 0.0"]
    assert RTOL == 1e-12 and ATOL == 1e-15
    # Integers, strings, booleans and structure must agree exactly.
    assert compare({**base, "n": 4}, base) == ["/n: 4, committed 3"]
    assert compare({**base, "t": False}, base) == ["/t: False, committed True"]
    assert compare({**base, "b": [0.0]}, base) == ["/b: 1 items, committed 2"]
    assert compare({k: v for k, v in base.items() if k != "s"}, base) == ["/s: only in the committed file"]
    assert compare({**base, "a": float("nan")}, base) == ["/a: nan, committed 1.0"]


def test_rounding_error_paths_compare_structure_counts_and_verdicts_only():
    committed = {"results": {"references": [{"err": 3.7e-10, "pairs": 8, "stable": True, "at": "θ=1"}]},
                 "reproducibility": {"rtol": RTOL, "atol": ATOL, "rounding_error_paths": ["/results/references"]}}
    moved = json.loads(json.dumps(committed))
    moved["results"]["references"][0].update(err=2.9e-10, at="θ=2")
    assert compare_records(moved, committed) == []
    moved["results"]["references"][0]["stable"] = False
    assert compare_records(moved, committed) == ["/results/references[0]/stable: False, committed True"]
    moved["results"]["references"][0].update(stable=True, err=float("inf"))
    assert compare_records(moved, committed) == ["/results/references[0]/err: inf, committed 3.7e-10"]
