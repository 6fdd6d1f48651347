"""findings() formats the results of another preset too, not only the committed quick report's.

Each experiment runs on a tiny configuration (its ``PRESETS["tiny"]``, or the tiny presets of
test_experiments_a for the rendering experiments; figures recorded, not drawn) and its folder's
findings sentence must come out: a sentence naming no NaN, that the index can show. (fit and
speed-vs-error have no tiny preset; their findings are checked on the committed report.)
"""

import pytest
from records import record_only
from test_experiments_a import TINY as RENDER_TINY

from experiments import load, runner, shading
from experiments.runner import findings_of, run_experiment

TINY = ("lobes", "energy-conservation", "reciprocity", "sampling", "stability")


@pytest.mark.parametrize("name", TINY)
def test_findings_of_a_tiny_run(name, monkeypatch, tmp_path):
    mod = load(name)
    monkeypatch.setitem(mod.PRESETS, "quick", mod.PRESETS["tiny"])
    monkeypatch.setattr(runner.Context, "figure", record_only)
    run_experiment(name, quick=True, seed=3, out=tmp_path, log=lambda *a: None)
    text = findings_of(tmp_path / name)
    assert isinstance(text, str) and len(text) > 30 and "nan" not in text.lower()


@pytest.mark.parametrize("name", ["shading", "attenuation", "ambient-vs-hemisphere", "convergence"])
def test_findings_of_the_tiny_configs_of_the_rendering_experiments(name, monkeypatch, tmp_path):
    mod, preset = RENDER_TINY[name]
    monkeypatch.setitem(mod.PRESETS, "quick", preset)
    monkeypatch.setattr(shading, "REFERENCE_SUBDIVISIONS", 3)
    monkeypatch.setattr(runner.Context, "figure", record_only)
    run_experiment(name, quick=True, seed=3, out=tmp_path, log=lambda *a: None)
    text = findings_of(tmp_path / name)
    assert isinstance(text, str) and len(text) > 30 and "nan" not in text.lower()
