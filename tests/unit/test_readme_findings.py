"""The README's experiment table and the report index say what the committed results say.

Every cell of the README's "what the quick report found" column is the
experiment's ``findings()`` sentence formatted from the committed
``reports/<name>/results.json`` (and ``timings.json`` for measured times):
if the README and the committed results disagree, these tests fail.
"""

import html
import json
import shutil
from pathlib import Path

from experiments import claims, names, runner
from experiments.runner import findings_of

ROOT = Path(__file__).resolve().parents[2]
REPORTS = ROOT / "reports"


def test_readme_column_equals_the_committed_results():
    found = claims.readme_findings((ROOT / "README.md").read_text(encoding="utf-8"))
    assert list(found) == names()
    expected = claims.expected_findings(REPORTS)
    wrong = {n: (found[n], expected[n]) for n in names() if found[n] != expected[n]}
    assert not wrong, f"README disagrees with reports/ (fix with `python -m experiments.claims --write`): {wrong}"


def test_check_fails_when_a_committed_number_changes(tmp_path, capsys):
    reports = tmp_path / "reports"
    shutil.copytree(REPORTS, reports)
    path = reports / "fit" / "results.json"
    record = json.loads(path.read_text())
    record["results"]["comparison"]["rows"][1]["delta"] += 1000.0
    path.write_text(json.dumps(record))
    assert claims.main(["--reports", str(reports)]) == 1
    assert "row 'fit'" in capsys.readouterr().err
    readme = tmp_path / "README.md"
    shutil.copy(ROOT / "README.md", readme)
    assert claims.main(["--readme", str(readme), "--reports", str(reports), "--write"]) == 0
    assert claims.main(["--readme", str(readme), "--reports", str(reports)]) == 0
    delta = record["results"]["comparison"]["rows"][1]["delta"]
    assert f"ΔWAIC {delta:.0f}" in readme.read_text(encoding="utf-8")


def test_speed_vs_error_states_auto_efficiency_rank_from_the_timings():
    # The rank is recomputed here from the measured efficiencies: exact renders first (fastest first),
    # then by 1/(MSE t) at the largest spp; auto's place is that of its best point set.
    timings = json.loads((REPORTS / "speed-vs-error" / "timings.json").read_text())
    text = findings_of(REPORTS / "speed-vs-error")
    for scene, der in timings["derived"].items():
        combos = der["combinations"]

        def key(item):
            c = item[1]
            if c["exact"]:
                return (0, c["seconds"][0])
            if c["efficiency_at_max_spp"] is None:
                return (1, c["seconds"][-1])
            return (2, -c["efficiency_at_max_spp"])

        ranked = [k for k, _ in sorted(combos.items(), key=key)]
        rank = 1 + next(i for i, k in enumerate(ranked) if k.startswith("auto ×"))
        assert f"ranks {rank}/{len(ranked)} on {scene}" in text or f", {rank}/{len(ranked)} on {scene}" in text
        if rank > 1:
            assert f"{ranked[0]} " in text, (scene, ranked[0])


def test_report_index_carries_each_experiments_findings(tmp_path):
    reports = tmp_path / "reports"
    shutil.copytree(REPORTS, reports)
    runner.write_index(reports)  # from the committed folders, nothing rerun
    md = (reports / "index.md").read_text(encoding="utf-8")
    page = (reports / "index.html").read_text(encoding="utf-8")
    for n in names():
        found = findings_of(reports / n)
        assert f"**Found:** {found}." in md
        assert f"<strong>Found:</strong> {html.escape(found)}.</p>" in page
