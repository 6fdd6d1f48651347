"""run_report(only=...) refuses an experiment name it does not know instead of running nothing."""

import pytest

from experiments.runner import run_report


def test_report_refuses_an_unknown_experiment_name(tmp_path):
    with pytest.raises(ValueError, match="unknown experiment.*'no-such'.*allowed: lobes"):
        run_report(quick=True, seed=0, out=tmp_path, only={"no-such"}, log=lambda *_: None)
    assert not any(tmp_path.iterdir())
