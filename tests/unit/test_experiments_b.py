"""The lobes, energy-conservation, reciprocity, sampling and stability experiments on tiny configs.

Each experiment runs through :func:`experiments.runner.run_experiment` with
its ``PRESETS["tiny"]`` standing in for the quick preset (a few seconds),
twice with the same seed (the second time without drawing the PNGs):
``results.json`` must carry the record keys, a summary and a headline,
contain no NaN or inf, name figures that exist, and be bit-identical
between the two runs. Wall times go to ``timings.json``,
never into the results.
"""

from __future__ import annotations

import json

import pytest

from experiments import MODULES, load
from experiments import runner
from experiments.runner import run_experiment
from records import RECORD_KEYS, record_only, reject_constant

EXPERIMENTS = ("lobes", "energy-conservation", "reciprocity", "sampling", "stability")


def _run_tiny(name, monkeypatch, out, seed=7, render=True):
    mod = load(name)
    monkeypatch.setitem(mod.PRESETS, "quick", mod.PRESETS["tiny"])
    with monkeypatch.context() as m:
        if not render:
            m.setattr(runner.Context, "figure", record_only)
        run_experiment(name, quick=True, seed=seed, out=out, log=lambda *a: None)
    return out / name


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_registered(name):
    assert name.replace("-", "_") in MODULES
    mod = load(name)
    assert mod.NAME == name and mod.DESCRIPTION
    assert {"quick", "full", "tiny"} <= set(mod.PRESETS)


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_tiny_run_is_complete_and_deterministic(name, monkeypatch, tmp_path):
    first = _run_tiny(name, monkeypatch, tmp_path / "a")
    second = _run_tiny(name, monkeypatch, tmp_path / "b", render=False)  # figures are not part of results.json
    raw = (first / "results.json").read_bytes()
    assert raw == (second / "results.json").read_bytes(), "same seed must give a bit-identical results.json"
    record = json.loads(raw, parse_constant=reject_constant)
    assert RECORD_KEYS <= set(record)
    assert record["name"] == name and record["preset"] == "quick" and record["seed"] == 7
    assert isinstance(record["summary"], str) and len(record["summary"]) > 40
    assert isinstance(record["headline"], dict) and record["headline"]
    assert record["results"], "the experiment returned no numbers"
    assert record["figures"], "the experiment saved no figure"
    for fig in record["figures"]:
        assert (first / fig["file"]).is_file()
        assert fig["caption"]
    timings = json.loads((first / "timings.json").read_text())
    assert timings["seconds"]
    assert "seconds" not in json.dumps(record["results"])
