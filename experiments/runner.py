"""Running experiments and building the report index, atomically.

An experiment writes into a staging folder ``<out>/.<name>.partial``; only
when it finishes is the staging folder swapped in for ``<out>/<name>``. An
interrupted run therefore leaves the previous report intact, and the next
run finds the stale staging folder and says what was interrupted.

The whole output folder is held with :func:`radiometry.io.lock_folder` while
a run or a report writes it: a second process is refused with a message
naming the holder (a staging folder is only ever called interrupted by the
one process allowed to write there), and a lock left by a killed run is
taken over with a note.
"""

from __future__ import annotations

import html
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from radiometry import __version__  # noqa: E402
from radiometry.io import atomic_path, lock_folder, write_json, write_text  # noqa: E402
from radiometry.validation import non_negative_int, positive_int  # noqa: E402

from . import MODULES, load, names  # noqa: E402
from .reproducibility import bound_for  # noqa: E402

__all__ = ["Context", "derive_seed", "run_experiment", "run_report", "write_index", "describe_all", "findings_of"]


def derive_seed(root: int, *tags: int) -> int:
    """An independent integer seed for the stream named by ``tags`` under the root seed."""
    import numpy as np

    return int(np.random.SeedSequence([root, *tags]).generate_state(1)[0])


@dataclass
class Context:
    """What an experiment needs to know: preset, seed, output folder, workers.

    Attributes
    ----------
    quick : bool
        The quick preset (the whole report within 10 minutes on 2 cores).
    seed : int
        Root seed; the experiment derives every generator from it.
    out : Path
        The experiment's (staging) output folder.
    jobs : int
        Worker processes for independent sweep points; an experiment asks
        for them through :meth:`workers`.
    figures : list of dict
        Figures saved so far, ``{"file", "caption"}``.
    jobs_read : bool
        Whether the experiment has looked at ``jobs``: one that never does
        runs serially, and the runner says so rather than ignore ``--jobs``.
    notes : list of str
        What the run did differently from what was asked (``--jobs`` it
        could not use); passed to ``log`` and written to ``results.json``.
    """

    quick: bool
    seed: int
    out: Path
    jobs: int = 1
    figures: list = field(default_factory=list)
    jobs_read: bool = field(default=False, compare=False, repr=False)
    notes: list = field(default_factory=list)

    def __getattribute__(self, name):
        if name == "jobs":
            object.__setattr__(self, "jobs_read", True)
        return object.__getattribute__(self, name)

    def __post_init__(self):
        # Checked here as the CLI checks its flags, for runs started from Python:
        # quick="no" would be truthy, and jobs=0 would quietly mean one process.
        if not isinstance(self.quick, bool):
            raise ValueError(f"quick must be True or False, got {self.quick!r}")
        non_negative_int("seed", self.seed)
        # Through __dict__: reading self.jobs here would count as the experiment reading it.
        positive_int("jobs", self.__dict__["jobs"])

    def workers(self, tasks: int) -> int:
        """Worker processes for ``tasks`` independent tasks: ``min(jobs, tasks)``.

        More ``--jobs`` than tasks is noted, not silently capped.
        """
        n = max(min(self.jobs, tasks), 1)
        if self.jobs > n:
            self.notes.append(f"note: --jobs {self.jobs}: this sweep has {tasks} independent "
                              f"task(s), so {n} worker process(es) ran")
        return n

    def figure(self, fig, name: str, caption: str) -> str:
        """Save a matplotlib figure as ``<name>.png`` and record its caption."""
        path = self.out / f"{name}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
        plt.close(fig)
        self.figures.append({"file": path.name, "caption": caption})
        return path.name


def _stale_notice(out: Path, name: str) -> str | None:
    staging = out / f".{name}.partial"
    old = out / f".{name}.old"
    notes = []
    if old.exists() and not (out / name).exists():
        # A crash between the two renames of the swap: the previous result is restored.
        os.replace(old, out / name)
        notes.append(f"note: restored the previous result of '{name}' after an interrupted swap")
    if staging.exists():
        shutil.rmtree(staging)
        notes.append(f"note: the previous run of '{name}' was interrupted; its partial output was discarded")
    return "\n".join(notes) or None


def run_experiment(name: str, *, quick: bool, seed: int, out, jobs: int = 1, log=print) -> dict:
    """Run one experiment and swap its finished folder into ``out/<name>``.

    Returns the results dict written to ``results.json``.

    Raises
    ------
    radiometry.io.FolderBusy
        When another process is writing ``out``.
    """
    mods = {load(m).NAME: load(m) for m in MODULES}
    if name not in mods:
        raise ValueError(f"unknown experiment {name!r}; allowed: {', '.join(mods)}")
    out = Path(out)
    with lock_folder(out, note=log):
        return _run_locked(mods[name], name, quick=quick, seed=seed, out=out, jobs=jobs, log=log)


def _run_locked(mod, name: str, *, quick: bool, seed: int, out: Path, jobs: int, log) -> dict:
    """:func:`run_experiment` once ``out`` is held by this process."""
    notice = _stale_notice(out, name)
    if notice:
        log(notice)
    staging = out / f".{name}.partial"
    # Before mkdir: bad options must not leave a staging folder behind.
    ctx = Context(quick=quick, seed=seed, out=staging, jobs=jobs)
    staging.mkdir()
    t0 = time.perf_counter()
    results = mod.run(ctx)
    elapsed = time.perf_counter() - t0
    if jobs > 1 and not ctx.jobs_read:
        ctx.notes.append(f"note: '{name}' runs in one process; --jobs {jobs} was not used")
    for note in ctx.notes:
        log(note)
    record = {
        "name": name,
        "description": mod.DESCRIPTION,
        "preset": "quick" if quick else "full",
        "seed": seed,
        "version": __version__,
        "reproducibility": bound_for(mod),
        "figures": ctx.figures,
        "summary": results.pop("summary", ""),
        "headline": results.pop("headline", {}),
        "results": results,
    }
    if ctx.notes:
        # Only when there are notes, so a plain run's results.json is unchanged.
        record["notes"] = ctx.notes
    # Wall time is reported but kept out of results.json so equal seeds give equal files.
    write_json(staging / "results.json", record)
    final = out / name
    old = out / f".{name}.old"
    if old.exists():
        shutil.rmtree(old)
    if final.exists():
        os.replace(final, old)
    os.replace(staging, final)
    if old.exists():
        shutil.rmtree(old)
    log(f"{name}: done in {elapsed:.1f} s -> {final}")
    record["seconds"] = elapsed
    return record


def describe_all() -> list[tuple[str, str]]:
    """``(name, description)`` of every registered experiment."""
    return [(load(m).NAME, load(m).DESCRIPTION) for m in MODULES]


def run_report(*, quick: bool, seed: int, out, jobs: int = 1, only=None, log=print) -> Path:
    """Run every experiment (or those in ``only``) and write the index pages.

    Returns the path of ``index.html``.
    """
    out = Path(out)
    unknown = sorted(set(only or ()) - set(names()))
    if unknown:
        raise ValueError(f"unknown experiment(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(names())}")
    with lock_folder(out, note=log):
        for name in names():
            if not only or name in only:
                run_experiment(name, quick=quick, seed=seed, out=out, jobs=jobs, log=log)
        return write_index(out)


def write_index(out) -> Path:
    """Write ``index.md`` and ``index.html`` from the ``results.json`` of every experiment folder in ``out``.

    Experiments not re-run this time keep their previous results in the index. Returns the path of
    ``index.html``.
    """
    out = Path(out)
    folders = [out / name for name in names() if (out / name / "results.json").is_file()]
    records = [json.loads((f / "results.json").read_text(encoding="utf-8")) for f in folders]
    found = {r["name"]: findings_of(f) for r, f in zip(records, folders)}
    write_text(out / "index.md", _index_md(records, found))
    write_text(out / "index.html", _index_html(records, found))
    return out / "index.html"


def findings_of(folder) -> str:
    """What an experiment's run found, one sentence formatted from the files in its report folder.

    Parameters
    ----------
    folder : path
        ``<out>/<name>``, holding ``results.json`` and (optionally) ``timings.json``.

    Returns
    -------
    str
        The experiment module's ``findings(record, timings)``: every number in it comes from
        ``results.json``, or from ``timings.json`` where it says so. The report index and the
        README's experiment table carry this sentence.
    """
    folder = Path(folder)
    record = json.loads((folder / "results.json").read_text(encoding="utf-8"))
    timings_path = folder / "timings.json"
    timings = json.loads(timings_path.read_text(encoding="utf-8")) if timings_path.is_file() else {}
    mods = {load(m).NAME: load(m) for m in MODULES}
    return mods[record["name"]].findings(record, timings)


def _headline_items(record) -> list[str]:
    return [f"{k}: {v}" for k, v in record.get("headline", {}).items()]


def _index_md(records, found) -> str:
    lines = ["# radiometry report", ""]
    for r in records:
        lines += [f"## {r['name']}", "", r["description"], "", f"**Found:** {found[r['name']]}.", "",
                  r.get("summary", ""), ""]
        lines += [f"- {h}" for h in _headline_items(r)]
        lines.append("")
        for f in r["figures"]:
            lines += [f"![{f['caption']}]({r['name']}/{f['file']})", "", f"*{f['caption']}*", ""]
    return "\n".join(lines)


def _index_html(records, found) -> str:
    esc = html.escape
    toc = "".join(f'<li><a href="#{esc(r["name"])}">{esc(r["name"])}</a> — {esc(r["description"])}</li>' for r in records)
    body = []
    for r in records:
        figs = "".join(
            f'<figure><a href="{esc(r["name"])}/{esc(f["file"])}"><img src="{esc(r["name"])}/{esc(f["file"])}" '
            f'alt="{esc(f["caption"])}"></a><figcaption>{esc(f["caption"])}</figcaption></figure>'
            for f in r["figures"]
        )
        heads = "".join(f"<li>{esc(h)}</li>" for h in _headline_items(r))
        body.append(
            f'<section id="{esc(r["name"])}"><h2>{esc(r["name"])}</h2><p>{esc(r["description"])}</p>'
            f'<p><strong>Found:</strong> {esc(found[r["name"]])}.</p>'
            f'<p>{esc(r.get("summary", ""))}</p><ul>{heads}</ul>{figs}'
            f'<p class="meta">preset {esc(r["preset"])}, seed {r["seed"]}, '
            f'<a href="{esc(r["name"])}/results.json">results.json</a></p></section>'
        )
    style = (
        "body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.45}"
        "figure{display:inline-block;margin:.5em;max-width:520px;vertical-align:top}"
        "img{max-width:100%;border:1px solid #ddd}figcaption{font-size:.9em;color:#444}"
        ".meta{font-size:.85em;color:#666}section{border-top:1px solid #ccc;margin-top:2em}"
    )
    return (
        f'<!doctype html><html lang="en"><head><meta charset="utf-8"><title>radiometry report</title>'
        f"<style>{style}</style></head><body><h1>radiometry report</h1><ul>{toc}</ul>{''.join(body)}</body></html>\n"
    )
