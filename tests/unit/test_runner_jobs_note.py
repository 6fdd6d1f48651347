"""An experiment that never looks at ``--jobs`` runs serially, and the runner says so.

Found by the issue 17 audit: ``radiometry run lobes --jobs 8`` ran in one
process and said nothing (lobes, reciprocity, speed-vs-error and others
never read ``ctx.jobs``).
"""

from __future__ import annotations

import types

import pytest

import experiments.runner as runner


@pytest.mark.parametrize("reads_jobs, notes", [(False, ["note: 'fake' runs in one process; --jobs 2 was not used"]),
                                               (True, [])])
def test_jobs_an_experiment_never_reads_are_said(monkeypatch, tmp_path, reads_jobs, notes):
    def run(ctx):
        return {"workers": ctx.jobs} if reads_jobs else {}

    module = types.SimpleNamespace(NAME="fake", DESCRIPTION="a stand-in", run=run)
    monkeypatch.setattr(runner, "MODULES", ("fake",))
    monkeypatch.setattr(runner, "load", lambda name: module)
    said = []
    runner.run_experiment("fake", quick=True, seed=0, out=tmp_path, jobs=2, log=said.append)
    assert [m for m in said if m.startswith("note:")] == notes
