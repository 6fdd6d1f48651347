"""Every command the README shows runs, as written, and shows what the README says.

The commands come from the README itself (its fenced ``sh`` and ``python``
blocks), so the README and the CLI cannot drift apart: a command added to the
README without a case here fails ``test_every_readme_command_has_a_case``, and
a case whose command left the README fails the same test. Each case may only
*shrink* a command to a small size by replacing a size option's value (the
replacement must match the README text, or the case fails), and checks the
property the README claims for it against a value computed another way where
there is one.

Commands run through ``bash -c`` in a fresh folder that holds a link to the
repository's ``experiments/`` (the README's paths are relative to a checkout),
with the ``radiometry`` script of the running interpreter first on PATH.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"


def _blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", text, flags=re.S | re.M)


def shell_commands(text: str) -> list[str]:
    """The commands of the ``sh`` blocks: continuation lines joined, comments dropped."""
    out = []
    for block in _blocks(text, "sh"):
        joined = re.sub(r"\\\n\s*", "", block)
        for line in joined.splitlines():
            command = re.sub(r"\s+#.*$", "", line).strip()
            if command and not command.startswith("#"):
                out.append(command)
    return out


def python_snippets(text: str) -> list[str]:
    return _blocks(text, "python")


@dataclass(frozen=True)
class Case:
    """How one README command is run at a small size and what it must show."""

    pattern: str                      # a regex matching exactly this README command
    check: Callable | None            # check(proc, cwd) -> None, asserting the README's claim
    shrink: tuple = ()                # (README text, replacement) pairs
    before: tuple = ()                # patterns of README commands run first, in the same folder
    slow: bool = False
    skip: str | None = None           # why this command is not run by pytest
    codes: tuple = (0,)               # exit codes the README documents for this command


def _json(proc):
    return json.loads(proc.stdout)


def _table(heading: str) -> list[str]:
    """The first cells of the README table whose header row starts with ``heading``."""
    section = README.read_text().split(heading, 1)[1].split("\n\n", 1)[0]
    return [line.split("|")[1] for line in section.splitlines()[2:]]


def check_help(proc, cwd):
    verbs = [item.split()[0] for cell in _table("| verb | what it does |") for item in re.findall(r"`([^`]+)`", cell)]
    assert len(verbs) >= 10
    for verb in verbs:
        assert re.search(rf"\b{verb}\b", proc.stdout), f"--help does not list the verb {verb!r}"


def _experiment_names() -> list[str]:
    return [re.search(r"`([a-z-]+)`", cell).group(1) for cell in _table("| experiment | what its plots show")]


def check_list(proc, cwd):
    names = _experiment_names()
    assert len(names) >= 10
    for name in names:
        assert name in proc.stdout, f"`radiometry list` does not list {name!r}"


def check_run_energy(proc, cwd):
    folder = cwd / "reports" / "energy-conservation"
    results = json.loads((folder / "results.json").read_text())
    assert results and (folder / "curves.png").stat().st_size > 0


def check_report(proc, cwd):
    for name in _experiment_names():
        assert (cwd / "reports" / name / "results.json").is_file(), name
    assert (cwd / "reports" / "index.html").is_file() and (cwd / "reports" / "index.md").is_file()


def _scene_size(path: Path) -> tuple[int, int]:
    camera = tomllib.loads(path.read_text())["camera"]
    return camera.get("height", 256), camera.get("width", 256)


def check_render_png(proc, cwd):
    import matplotlib.image

    image = matplotlib.image.imread(cwd / "ggx.png")
    assert image.shape[:2] == _scene_size(ROOT / "experiments/scenes/ggx_dome.toml")
    assert np.ptp(image[..., :3]) > 0.1, "the preview is blank"


def check_render_exr_json(proc, cwd):
    from radiometry.io import load_image

    summary = _json(proc)
    image = load_image(cwd / "shadow.exr")
    height, width = _scene_size(ROOT / "experiments/scenes/point_shadow.toml")
    assert image.shape == (height, width, 3)
    assert summary["spp"] * width * height == summary["samples"]
    # The JSON's mean radiance is the mean of the image it wrote: float32 on disk rounds each
    # pixel by at most 2^-24 relative, so the two means agree to 1e-7.
    mean = image.reshape(-1, 3).astype(np.float64).mean(axis=0)
    np.testing.assert_allclose(summary["mean_radiance"], mean, rtol=1e-7)
    assert set(summary["plans"]) == {"floor", "glossy"} and summary["seconds"] > 0


def check_probe(proc, cwd):
    """The MIS estimate agrees with an independent BRDF-sampling estimate of the same point."""
    mis = _json(proc)
    other = subprocess.run(
        proc.args.replace("--estimator mis", "--estimator brdf --seed 7"), shell=True, cwd=cwd,
        env=_env(), capture_output=True, text=True, timeout=600, executable="/bin/bash",
    )
    assert other.returncode == 0, other.stderr
    brdf = json.loads(other.stdout)
    for key in ("radiance", "irradiance"):
        a, b = np.array(mis[key]), np.array(brdf[key])
        sa, sb = np.array(mis[key + "_stderr"]), np.array(brdf[key + "_stderr"])
        assert np.all(sa > 0) and np.all(sb > 0)
        # Two independent estimates of one value: |a - b| within 5 combined sigma (two-sided p ~ 6e-7 per channel).
        assert np.all(np.abs(a - b) <= 5 * np.hypot(sa, sb)), (key, a, b, sa, sb)


def check_albedo(proc, cwd):
    """GGX with alpha = 1, F0 = 1 at normal incidence: the albedo is 1 - ln 2.

    With wo = n, D = 1/pi, Lambda(wo) = 0 and Lambda(wi) = (1/cos - 1)/2, so
    R = 1/2 int_0^{pi/2} G2 sin dtheta = int_0^1 c/(1 + c) dc = 1 - ln 2.
    """
    out = _json(proc)
    expected = 1 - math.log(2)
    assert out["samples"] > 0 and out["stderr"] > 0
    # Monte Carlo against the closed form: within 5 standard errors (two-sided p ~ 6e-7), seed 0 as the README runs it.
    assert abs(out["albedo"] - expected) <= 5 * out["stderr"], (out, expected)


def check_check(proc, cwd):
    lines = proc.stdout.lower()
    for prop in ("energy", "recipro", "negativ"):
        assert prop in lines, f"`check` does not report {prop!r}"


def check_gonio(proc, cwd):
    with open(cwd / "data.csv", newline="") as f:
        rows = list(csv.DictReader(row for row in f if not row.startswith("#")))
    assert len(rows) >= 50
    assert all(math.isfinite(float(v)) for row in rows for v in row.values() if _is_number(v))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def check_fit(proc, cwd):
    """Both parameters the README names are sampled, and the truth the gonio command used is inside the 95 % intervals."""
    summary = json.loads((cwd / "fit" / "fit.json").read_text())
    for name, truth in (("alpha_x", 0.1), ("alpha_y", 0.3)):
        assert name in summary["sampled"], f"{name} was not fitted: sampled {summary['sampled']}"
        low, high = summary["summary"][name]["p2.5"], summary["summary"][name]["p97.5"]
        assert low <= truth <= high, (name, low, high, truth)


def check_bench(proc, cwd):
    assert isinstance(_json(proc), dict)


CASES = {
    "help": Case(r"radiometry --help", check_help),
    "list": Case(r"radiometry list", check_list),
    "run": Case(r"radiometry run energy-conservation --quick", check_run_energy),
    "report": Case(r"radiometry report --quick", check_report, slow=True),
    "setup-report": Case(r"pip install -e \. && radiometry report --quick", None,
                         skip="installs the package: CI runs it on a fresh checkout; its report half runs in 'report'"),
    "setup-tests": Case(r"pip install -e '\.\[test\]' && python -m pytest", None,
                        skip="the test command itself: .ci/run runs it as written (test_ci_runs_the_readme_test_command)"),
    "render-png": Case(r"radiometry render experiments/scenes/ggx_dome\.toml .*", check_render_png,
                       shrink=(("--spp 64", "--spp 4"),)),
    "render-exr": Case(r"radiometry render experiments/scenes/point_shadow\.toml .*", check_render_exr_json),
    "probe": Case(r"radiometry probe .*", check_probe, shrink=(("--samples 65536", "--samples 16384"),)),
    "albedo": Case(r"radiometry albedo .*", check_albedo),
    "check": Case(r"radiometry check .*", check_check, codes=(0, 1, 3)),
    "gonio": Case(r"radiometry gonio .*", check_gonio),
    "fit": Case(r"radiometry fit .*", check_fit, before=(r"radiometry gonio .*",)),
    "bench": Case(r"radiometry bench .*", check_bench, slow=True),
}


def _match(pattern: str, commands: list[str]) -> list[str]:
    return [c for c in commands if re.fullmatch(pattern, c)]


def test_every_readme_command_has_a_case():
    commands = shell_commands(README.read_text())
    assert commands, "the README shows no commands"
    for command in commands:
        owners = [name for name, case in CASES.items() if re.fullmatch(case.pattern, command)]
        assert len(owners) == 1, f"README command {command!r} is matched by {owners or 'no case'}"
    for name, case in CASES.items():
        assert _match(case.pattern, commands), f"case {name!r} matches no README command: update it"


def test_ci_runs_the_readme_test_command():
    commands = shell_commands(README.read_text())
    (test_command,) = _match(CASES["setup-tests"].pattern, commands)
    assert test_command in (ROOT / ".ci" / "run").read_text()


def _env() -> dict:
    env = dict(os.environ)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    env["MPLBACKEND"] = "Agg"
    return env


def _run(command: str, cwd: Path, case: Case):
    for old, new in case.shrink:
        assert old in command, f"the README command changed: {old!r} is no longer in {command!r}"
        command = command.replace(old, new)
    return subprocess.run(command, shell=True, cwd=cwd, env=_env(), capture_output=True, text=True,
                          timeout=1800, executable="/bin/bash")


def _params():
    for name, case in CASES.items():
        marks = []
        if case.slow:
            marks.append(pytest.mark.slow)
        if case.skip:
            marks.append(pytest.mark.skip(reason=case.skip))
        yield pytest.param(name, marks=marks, id=name)


@pytest.fixture
def workdir(tmp_path):
    (tmp_path / "experiments").symlink_to(ROOT / "experiments")
    return tmp_path


@pytest.mark.parametrize("name", list(_params()))
def test_readme_command(name, workdir):
    case = CASES[name]
    commands = shell_commands(README.read_text())
    for pattern in case.before:
        (first,) = _match(pattern, commands)
        prior = _run(first, workdir, next(c for c in CASES.values() if c.pattern == pattern))
        assert prior.returncode == 0, prior.stderr
    (command,) = _match(case.pattern, commands)
    proc = _run(command, workdir, case)
    assert proc.returncode in case.codes, f"{command}: exit {proc.returncode}\n{proc.stderr}"
    case.check(proc, workdir)


def test_readme_python_snippets_run(workdir):
    snippets = python_snippets(README.read_text())
    assert snippets
    for snippet in snippets:
        proc = subprocess.run([sys.executable, "-c", snippet], cwd=workdir, env=_env(),
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"README snippet failed:\n{snippet}\n{proc.stderr}"
