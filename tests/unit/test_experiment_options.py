"""The experiments' options: nothing accepted and then left unused without a word.

More ``--jobs`` than a sweep has tasks used to be capped silently, and the
note for an experiment that never reads ``--jobs`` reached only the log;
now both are said in the log and listed under ``notes`` in
``results.json``. Options given from Python are checked as the CLI checks
its flags.
"""

from __future__ import annotations

import json
import types

import pytest

from experiments import runner
from experiments.runner import Context


def _fake(name, uses_pool: bool, tasks: int = 3):
    def run(ctx):
        if uses_pool:
            ctx.workers(tasks)
        return {"summary": "", "value": 1}
    return types.SimpleNamespace(NAME=name, DESCRIPTION="a stand-in", run=run)


@pytest.fixture
def fake_registry(monkeypatch):
    mods = {"serial": _fake("serial", False), "pooled": _fake("pooled", True)}
    monkeypatch.setattr(runner, "MODULES", tuple(mods))
    monkeypatch.setattr(runner, "load", lambda m: mods[m])
    return mods


def _notes_said(name, jobs, tmp_path):
    said = []
    record = runner.run_experiment(name, quick=True, seed=0, out=tmp_path, jobs=jobs, log=said.append)
    return record, [m for m in said if m.startswith("note:")]


def test_jobs_on_an_experiment_without_a_parallel_sweep_is_in_results_json(fake_registry, tmp_path):
    record, said = _notes_said("serial", 4, tmp_path)
    note = "note: 'serial' runs in one process; --jobs 4 was not used"
    assert said == [note]
    assert json.loads((tmp_path / "serial" / "results.json").read_text())["notes"] == [note]
    assert record["notes"] == [note]


def test_more_jobs_than_tasks_is_noted(fake_registry, tmp_path):
    _, said = _notes_said("pooled", 8, tmp_path)
    note = "note: --jobs 8: this sweep has 3 independent task(s), so 3 worker process(es) ran"
    assert said == [note]
    assert json.loads((tmp_path / "pooled" / "results.json").read_text())["notes"] == [note]


@pytest.mark.parametrize("name, jobs", [("serial", 1), ("pooled", 1), ("pooled", 3)])
def test_usable_jobs_leave_results_json_as_it_was(fake_registry, tmp_path, name, jobs):
    assert _notes_said(name, jobs, tmp_path)[1] == []
    assert "notes" not in json.loads((tmp_path / name / "results.json").read_text())


def test_workers_is_the_smaller_of_jobs_and_tasks(tmp_path):
    ctx = Context(quick=True, seed=0, out=tmp_path, jobs=4)
    assert not ctx.jobs_read  # checking the options in __post_init__ does not count as reading
    assert [ctx.workers(t) for t in (1, 4, 9)] == [1, 4, 4]
    assert ctx.jobs_read


@pytest.mark.parametrize("kw, name", [
    (dict(quick="no"), "quick"), (dict(jobs=0), "jobs"), (dict(jobs=2.0), "jobs"), (dict(seed=-1), "seed"),
])
def test_context_checks_its_options(tmp_path, kw, name):
    with pytest.raises(ValueError, match=rf"^{name} must be"):
        Context(**(dict(quick=True, seed=0, out=tmp_path) | kw))


def test_bad_options_leave_no_staging_folder(fake_registry, tmp_path):
    with pytest.raises(ValueError, match="jobs must be"):
        runner.run_experiment("serial", quick=True, seed=0, out=tmp_path, jobs=0, log=lambda s: None)
    assert not (tmp_path / ".serial.partial").exists()

