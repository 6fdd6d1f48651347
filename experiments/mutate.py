"""Mutation testing: plant one small bug at a time and see whether the tests notice.

``python -m experiments.mutate --module radiometry/lights.py --max-mutants 30 --seed 0``
parses the module with :mod:`ast`, lists every mutant of the kinds in
:data:`KINDS` (an arithmetic or comparison operator swapped, a number
changed, a negation or ``not`` dropped, ``and``/``or`` swapped, a returned
value replaced by ``None``), draws a reproducible sample of them, and runs
the module's tests of :data:`TEST_MAP` against each mutant in turn. A
mutant is *killed* when the tests fail, *timeout* when they run past the
time limit (counted as killed, as mutmut does), *survived* when they pass,
and *equivalent* when it survived and ``docs/mutation.md`` argues that it
cannot change any output. The kill rate is (killed + timeout) over the
mutants that are not equivalent.

How a mutant runs. The source tree is copied once into a temporary folder
and never written to again, neither there nor in the worktree. Each mutant
is compiled from the mutated syntax tree with the original file name and
line numbers, and a ``sitecustomize`` placed first on ``PYTHONPATH`` loads
that code object in place of the module's in the test process and in every
Python process it starts. The file on disk stays the original, so numba's
disk cache of the unmutated kernels stays valid: a mutant outside the
kernels reuses one cache warmed by the baseline run. A mutant inside a
kernel, or at module level where a kernel may read it as a frozen global,
gets an empty cache of its own, because numba stores a callee's code inside
each caller's cache entry and checks only the caller's file (see
:mod:`radiometry.jit`); such a mutant pays for compiling its kernels.

References
----------
DeMillo, Lipton, Sayward (1978), "Hints on test data selection: help for
the practicing programmer", Computer 11(4); mutmut, https://github.com/boxed/mutmut
(the timeout-counts-as-killed convention).
"""

from __future__ import annotations

import argparse
import ast
import copy
import dataclasses
import inspect
import json
import marshal
import os
import random
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["KINDS", "TEST_MAP", "Mutant", "main", "mutants_of", "run"]

ROOT = Path(__file__).resolve().parent.parent

#: The tests that exercise each module: groups of pytest arguments (paths, node
#: ids, ``-k`` expressions), run in turn with ``-x`` until one fails, so the
#: fastest killers come first. A module missing here cannot be mutated: say
#: which tests see it first.
TEST_MAP: dict[str, list[str]] = {
    **{
        f"radiometry/brdfs/{module}.py": [
            (f"tests/unit/test_brdf_contract.py tests/unit/test_brdf_single_row_operands.py "
             f"tests/unit/test_closed_form_albedo.py -k '{k}'"),
            *([f"{extra} -k '{k}'"] if extra else []),
            f"tests/unit/test_checks.py tests/statistical/test_brdf_properties.py -k '{k}'",
        ]
        for module, k, extra in [
            ("base", "lambert or ggx or mirror or blinn", "tests/unit/test_declared_range_ends.py"),
            ("lambert", "lambert", "tests/unit/test_declared_range_ends.py"),
            ("mirror", "mirror", "tests/unit/test_mirror_horizon.py tests/unit/test_declared_range_ends.py"),
            ("phong", "phong", "tests/unit/test_brdf_phong.py tests/unit/test_declared_range_ends.py"),
            ("microfacet", "ggx or beckmann or microfacet",
             "tests/unit/test_brdf_microfacet.py tests/unit/test_fresnel_schlick.py "
             "tests/unit/test_declared_range_ends.py"),
            ("ward", "ward", "tests/unit/test_brdf_microfacet.py tests/unit/test_ward_tiny_roughness.py "
                             "tests/unit/test_declared_range_ends.py"),
            ("ashikhmin_shirley", "ashikhmin", "tests/unit/test_ashikhmin_shirley_formula.py "
                                               "tests/unit/test_fresnel_schlick.py tests/unit/test_declared_range_ends.py"),
        ]
    },
    "radiometry/estimators.py": [
        ("tests/unit/test_kernel_inputs.py tests/unit/test_surface_point_shapes.py "
         "tests/unit/test_ambient_and_inside_convex.py tests/unit/test_shade_batches.py"),
        "tests/unit/test_mis_weights.py tests/unit/test_delta_light_cosine.py tests/unit/test_tangent_sources.py",
        "tests/unit/test_hemispherical.py",
        "tests/statistical/test_estimators.py -k 'not converges_faster'",
    ],
    "radiometry/lights.py": [
        ("tests/unit/test_lights.py tests/unit/test_light_defaults.py tests/unit/test_illumination.py "
         "tests/unit/test_delta_light_cosine.py tests/unit/test_radiance_range.py tests/unit/test_envmap_alpha.py"),
        "tests/unit/test_hemispherical.py tests/unit/test_brdf_phong.py",
    ],
    "radiometry/rays.py": [
        ("tests/unit/test_rays.py tests/unit/test_spawn_side.py tests/unit/test_shadow_ray_batches.py "
         "tests/unit/test_embree.py"),
        "tests/robustness/test_scene_extent.py",
    ],
    "radiometry/checks.py": [
        "tests/unit/test_cli_checks.py",
        "tests/unit/test_checks.py tests/unit/test_reciprocity_tolerance.py tests/unit/test_stability_references.py",
    ],
    "radiometry/fit.py": [
        ("tests/unit/test_fit.py tests/unit/test_fit_timing.py tests/unit/test_fit_prior_box.py "
         "tests/unit/test_fit_goodness.py -k 'not recovers and not waic'"),
        "tests/unit/test_fit.py -k 'recovers or waic'",
    ],
}

#: The mutation kinds, each with what it plants.
KINDS = {
    "arith": "swap + and -, * and /, ** to *",
    "compare": "swap < and <=, > and >=, == and !=",
    "number": "change a number c to c + 1 and to 2 c (0 to 1, 1 to 0 and 2, True and False swapped)",
    "negation": "drop a unary minus or a not",
    "boolop": "swap and and or",
    "return": "return None instead of the value",
}

_ARITH = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.Pow: ast.Mult}
_COMPARE = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq, ast.NotEq: ast.Eq}
_BOOLOP = {ast.And: ast.Or, ast.Or: ast.And}
#: Functions that hold the tests' inputs, not the lab's physics (a model's example
#: parameters): a mutant there changes what is tested, not what is computed.
_TEST_INPUTS = {"examples"}


@dataclasses.dataclass(frozen=True)
class Mutant:
    """One planted bug: the node it changes (by its index in ``ast.walk`` order) and how.

    ``path`` is relative to the tree root; ``kernel`` says whether the mutant
    needs a fresh numba cache (inside a kernel, or at module level);
    ``occurrence`` numbers identical changes within one function.
    """

    path: str
    index: int
    kind: str
    choice: int
    line: int
    col: int
    qualname: str
    before: str
    after: str
    kernel: bool
    occurrence: int = 1

    @property
    def key(self) -> str:
        """The line-free identity the list of equivalent mutants uses."""
        n = f" #{self.occurrence}" if self.occurrence > 1 else ""
        return f"{self.path}::{self.qualname}::{self.before} -> {self.after}{n}"

    def describe(self) -> str:
        """``path:line:col (qualname) [kind] before -> after``."""
        return f"{self.path}:{self.line}:{self.col} ({self.qualname}) [{self.kind}] {self.before} -> {self.after}"


def _is_kernel_decorator(node: ast.expr) -> bool:
    target = node.func if isinstance(node, ast.Call) else node
    return (isinstance(target, ast.Name) and target.id == "kernel") or (
        isinstance(target, ast.Attribute) and target.attr == "kernel"
    )


def _skipped_subtrees(tree: ast.Module) -> set[int]:
    """Ids of the nodes no mutant may touch: docstrings, annotations, decorators, ``__all__``,
    f-strings, and the functions of :data:`_TEST_INPUTS`."""
    skip: list[ast.AST] = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                skip.append(body[0])
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            skip.extend(node.decorator_list)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            skip.extend(a.annotation for a in ast.walk(node.args) if isinstance(a, ast.arg) and a.annotation)
            if node.returns is not None:
                skip.append(node.returns)
        if isinstance(node, ast.AnnAssign):
            skip.append(node.annotation)
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            skip.append(node)
        if isinstance(node, ast.JoinedStr):
            skip.append(node)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name in _TEST_INPUTS:
            skip.append(node)
    return {id(n) for s in skip for n in ast.walk(s)}


def _contexts(tree: ast.Module) -> dict[int, tuple[str, bool]]:
    """Map node id to (qualified name of the enclosing function or class, needs a fresh cache)."""
    out: dict[int, tuple[str, bool]] = {}

    def visit(node: ast.AST, qual: str, fresh: bool) -> None:
        for child in ast.iter_child_nodes(node):
            q, f = qual, fresh
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                q = f"{qual}.{child.name}" if qual else child.name
                if isinstance(child, ast.ClassDef):
                    f = fresh
                else:
                    nested = any(
                        _is_kernel_decorator(d)
                        for n in ast.walk(child)
                        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
                        for d in n.decorator_list
                    )
                    # A function that is, or defines, a kernel; a plain function is safe
                    # even inside a module-level context.
                    f = nested
            out[id(child)] = (q or "<module>", f)
            visit(child, q, f)

    # Module-level code can be a global a kernel freezes at compile time.
    visit(tree, "", True)
    return out


def _numbers(value) -> list:
    if isinstance(value, bool):
        return [not value]
    if value == 0:
        return [1]
    if value == 1:
        return [0, 2]
    return [value + 1, value * 2]


def _candidates(node: ast.AST) -> list[tuple[str, int]]:
    """The (kind, choice) mutations that apply to ``node``."""
    if isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in _ARITH:
        return [("arith", 0)]
    if isinstance(node, ast.Compare):
        return [("compare", i) for i, op in enumerate(node.ops) if type(op) in _COMPARE]
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, complex):
        return [("number", i) for i in range(len(_numbers(node.value)))]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.Not)):
        return [("negation", 0)]
    if isinstance(node, ast.BoolOp):
        return [("boolop", 0)]
    if isinstance(node, ast.Return) and node.value is not None and not (
        isinstance(node.value, ast.Constant) and node.value.value is None
    ):
        return [("return", 0)]
    return []


def _mutate_node(node: ast.AST, kind: str, choice: int) -> ast.AST:
    """A mutated copy of ``node`` (the replacement to put where it was)."""
    new = copy.deepcopy(node)
    if kind == "arith":
        new.op = _ARITH[type(node.op)]()
    elif kind == "compare":
        new.ops[choice] = _COMPARE[type(node.ops[choice])]()
    elif kind == "number":
        new.value = _numbers(node.value)[choice]
    elif kind == "negation":
        new = copy.deepcopy(node.operand)
    elif kind == "boolop":
        new.op = _BOOLOP[type(node.op)]()
    elif kind == "return":
        new.value = ast.Constant(value=None)
    return new


def _show(node: ast.AST) -> str:
    text = " ".join(ast.unparse(node).split())
    return text if len(text) <= 90 else text[:87] + "..."


def _swap(tree: ast.AST, target: ast.AST, replacement: ast.AST) -> ast.AST:
    """``tree`` with the node ``target`` (by identity) replaced by ``replacement``."""

    class Swap(ast.NodeTransformer):
        def generic_visit(self, node):
            return replacement if node is target else super().generic_visit(node)

    return Swap().visit(tree)


def _shown(parent: ast.AST | None, node: ast.AST, kind: str, choice: int) -> tuple[str, str]:
    """Before and after, as source: a number or negation inside its enclosing expression."""
    mutated = _mutate_node(node, kind, choice)
    if kind in ("number", "negation") and isinstance(parent, ast.expr):
        pos = next(i for i, n in enumerate(ast.walk(parent)) if n is node)
        clone = copy.deepcopy(parent)
        return _show(parent), _show(_swap(clone, list(ast.walk(clone))[pos], mutated))
    return _show(node), _show(mutated)


def mutants_of(path: str, root: Path = ROOT) -> list[Mutant]:
    """Every mutant of the module at ``root / path``, in source order."""
    tree = ast.parse((root / path).read_text())
    skip = _skipped_subtrees(tree)
    ctx = _contexts(tree)
    parents = {id(c): n for n in ast.walk(tree) for c in ast.iter_child_nodes(n)}
    found = []
    for index, node in enumerate(ast.walk(tree)):
        if id(node) in skip:
            continue
        for kind, choice in _candidates(node):
            qual, fresh = ctx.get(id(node), ("<module>", True))
            before, after = _shown(parents.get(id(node)), node, kind, choice)
            found.append(((node.lineno, node.col_offset, index, choice), kind, choice, index, qual, before, after,
                          fresh))
    found.sort(key=lambda f: f[0])
    out, seen = [], {}
    for (line, col, _, _), kind, choice, index, qual, before, after, fresh in found:
        # The n-th identical change in one function gets "#n", so keys stay unique and line-free.
        n = seen[(qual, before, after)] = seen.get((qual, before, after), 0) + 1
        out.append(Mutant(path, index, kind, choice, line, col, qual, before, after, fresh, n))
    return out


def mutated_code(mutant: Mutant, root: Path):
    """The module's code object with ``mutant`` applied, named for the original file."""
    file = root / mutant.path
    tree = ast.parse(file.read_text())
    target = list(ast.walk(tree))[mutant.index]
    tree = ast.fix_missing_locations(_swap(tree, target, _mutate_node(target, mutant.kind, mutant.choice)))
    return compile(tree, str(file), "exec", dont_inherit=True)


def install_hook() -> None:
    """Load the mutated module named by ``RADIOMETRY_MUTANT`` in place of the original (run at startup).

    Self-contained: its source is written out as the ``sitecustomize`` of the
    test processes, which import nothing of the tree under test.
    """
    import importlib.abc
    import importlib.machinery
    import importlib.util
    import json
    import marshal
    import os
    import sys

    spec_file = os.environ.get("RADIOMETRY_MUTANT")
    if not spec_file:
        return
    with open(spec_file) as f:
        spec = json.load(f)
    with open(spec["code"], "rb") as f:
        code = marshal.load(f)

    class Loader(importlib.machinery.SourceFileLoader):
        def get_code(self, fullname):
            return code

    class Finder(importlib.abc.MetaPathFinder):
        def find_spec(self, fullname, path, target=None):
            if fullname != spec["module"]:
                return None
            return importlib.util.spec_from_file_location(fullname, spec["file"],
                                                          loader=Loader(fullname, spec["file"]))

    sys.meta_path.insert(0, Finder())


def _module_name(path: str) -> str:
    return path.removesuffix(".py").replace("/", ".")


def _dependents(root: Path, path: str) -> set[str]:
    """``path`` and every module of its package tree that imports from it, directly or not.

    An edge is a ``from X import ...`` or ``import X`` naming a module file;
    a package's ``__init__`` re-exports classes, not kernels, so no edge
    goes through one.
    """
    top = Path(path).parts[0]
    files = {f.relative_to(root).as_posix() for f in (root / top).rglob("*.py")}
    imports: dict[str, set[str]] = {}
    for f in files:
        pkg = Path(f).parent.parts
        found = set()
        for node in ast.walk(ast.parse((root / f).read_text())):
            if isinstance(node, ast.ImportFrom):
                base = list(pkg[: len(pkg) - node.level + 1]) if node.level else []
                stem = base + (node.module.split(".") if node.module else [])
                found.add("/".join(stem) + ".py")
                found.update("/".join(stem + [a.name]) + ".py" for a in node.names)
            elif isinstance(node, ast.Import):
                found.update(a.name.replace(".", "/") + ".py" for a in node.names)
        imports[f] = found & files
    out, todo = {path}, [path]
    while todo:
        done = todo.pop()
        for f, deps in imports.items():
            if done in deps and f not in out:
                out.add(f)
                todo.append(f)
    return out


class _Workspace:
    """A copy of the tree, a warm numba cache, and the ``sitecustomize`` that loads a mutant."""

    def __init__(self, root: Path, base: Path):
        self.base = base
        self.tree = base / "tree"
        ignore = shutil.ignore_patterns(".git", "__pycache__", "*.egg-info", ".pytest_cache", ".hypothesis")
        shutil.copytree(root, self.tree, ignore=ignore)
        (base / "boot").mkdir()
        (base / "boot" / "sitecustomize.py").write_text(inspect.getsource(install_hook) + "\n\ninstall_hook()\n")
        self.warm_cache = base / "numba-warm"

    def kernel_cache(self, path: str, dest: Path) -> Path:
        """A copy of the warm cache without the kernels of ``path`` and of the modules that import it.

        Those kernels may hold the mutated code (inlined callees, frozen
        globals), and numba would take their entries as valid because the
        files on disk are unchanged; every other entry is.
        """
        from numba.core.caching import _CacheLocator

        if self.warm_cache.is_dir():
            shutil.copytree(self.warm_cache, dest)
        for module in _dependents(self.tree, path):
            file = self.tree / module
            for entry in (dest / _CacheLocator.get_suitable_cache_subpath(str(file))).glob(f"{file.stem}.*"):
                entry.unlink()
        return dest

    def env(self, cache: Path, spec: Path | None) -> dict[str, str]:
        env = dict(os.environ)
        env["PYTHONPATH"] = f"{self.base / 'boot'}{os.pathsep}{self.tree}"
        env["NUMBA_CACHE_DIR"] = str(cache)
        env["MPLBACKEND"] = "Agg"
        env.pop("RADIOMETRY_MUTANT", None)
        if spec is not None:
            env["RADIOMETRY_MUTANT"] = str(spec)
        return env

    def pytest(self, groups: list[str], env: dict[str, str], timeout: float | None) -> tuple[str, float, str]:
        """Run each group of pytest arguments in turn until one fails or the time is up.

        Returns (passed | failed | timeout, seconds, the failing test or the last totals line).
        """
        t0 = time.perf_counter()
        tail = ""
        for group in groups:
            cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "--tb=line",
                   *shlex.split(group)]
            proc = subprocess.Popen(cmd, cwd=self.tree, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True, start_new_session=True)
            left = None if timeout is None else max(timeout - (time.perf_counter() - t0), 1.0)
            try:
                out, _ = proc.communicate(timeout=left)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, 9)
                proc.communicate()
                return "timeout", time.perf_counter() - t0, group
            lines = [ln for ln in out.splitlines() if ln.strip()]
            # The short summary (-ra) names the failing test; else the totals line.
            failed = [ln for ln in lines if ln.startswith(("FAILED", "ERROR"))]
            tail = (failed or lines[-1:] or [""])[0][:200]
            if proc.returncode != 0:
                self.last_output = out
                return "failed", time.perf_counter() - t0, tail
        return "passed", time.perf_counter() - t0, tail


def _equivalents(path: Path) -> dict[str, str]:
    """Mutant keys argued equivalent in ``docs/mutation.md``: lines ``- `KEY` - why``."""
    if not path.is_file():
        return {}
    out = {}
    for m in re.finditer(r"^- `([^`]+ -> [^`]+)`\s*[-:—]\s*(.+)$", path.read_text(), re.MULTILINE):
        out[m.group(1)] = m.group(2).strip()
    return out


def _time_limit(baseline: float) -> float:
    """A mutant may take three times the unmutated run (which compiled every kernel), and at least 30 s more."""
    return max(3 * baseline, baseline + 30)


def run(modules: list[str], *, max_mutants: int | None, seed: int, jobs: int, root: Path = ROOT,
        test_map: dict[str, list[str]] | None = None, only: set[str] | None = None,
        budget: float | None = None, checkpoint=None, log=print) -> dict:
    """Mutate each module in turn and run its mapped tests against every sampled mutant.

    Parameters
    ----------
    modules : list of str
        Module paths relative to ``root`` (``radiometry/lights.py``).
    max_mutants : int or None
        Sample at most this many mutants per module (all when None), drawn by
        ``random.Random(seed).sample`` from the mutants in source order, and
        run in the order drawn.
    seed : int
        Seed of the sample.
    jobs : int
        Mutants run at once.
    root : Path
        The tree to copy (the repository root).
    test_map : dict, optional
        Module path -> pytest arguments; :data:`TEST_MAP` by default.
    only : set of str, optional
        Run only the mutants with these keys (of the sample), e.g. the
        survivors of an earlier report after new tests.
    budget : float, optional
        Seconds per module (the unmutated run included) after which no
        further mutant starts; the ones not run are counted in ``not_run``.
    checkpoint : callable, optional
        Called with the report so far after every mutant (to save it).

    Returns
    -------
    dict
        Per module: counts, kill rate, seconds, and every mutant with its outcome.
    """
    import threading
    from concurrent.futures import ThreadPoolExecutor

    lock = threading.Lock()

    test_map = TEST_MAP if test_map is None else test_map
    equivalents = _equivalents(root / "docs" / "mutation.md")
    report = {"seed": seed, "max_mutants": max_mutants, "date": time.strftime("%Y-%m-%d", time.gmtime()),
              "modules": {}}
    with tempfile.TemporaryDirectory(prefix="radiometry-mutate-") as tmp:
        ws = _Workspace(root, Path(tmp))
        for path in modules:
            tests = test_map[path]
            everything = mutants_of(path, root)
            # Run in the order drawn, so that a time budget cuts a random subset, not the end of the file.
            k = len(everything) if max_mutants is None else min(max_mutants, len(everything))
            sample = random.Random(seed).sample(everything, k)
            if only is not None:
                sample = [m for m in sample if m.key in only]
            t0 = time.perf_counter()
            shutil.rmtree(ws.warm_cache, ignore_errors=True)
            status, cold, tail = ws.pytest(tests, ws.env(ws.warm_cache, None), None)
            if status != "passed":
                raise RuntimeError(f"{path}: the unmutated tests fail ({tail}); fix them before mutating:\n"
                                   + ws.last_output[-3000:])
            log(f"{path}: {len(everything)} mutants, {len(sample)} sampled (seed {seed}); "
                f"unmutated run {cold:.0f} s, compiling the kernels")

            results: list[dict] = []

            def one(i_m):
                i, m = i_m
                if budget is not None and time.perf_counter() - t0 > budget:
                    return
                spec_dir = ws.base / f"mutant-{i}"
                spec_dir.mkdir()
                try:
                    (spec_dir / "code.bin").write_bytes(marshal.dumps(mutated_code(m, ws.tree)))
                    spec = spec_dir / "spec.json"
                    spec.write_text(json.dumps({"module": _module_name(m.path), "file": str(ws.tree / m.path),
                                                "code": str(spec_dir / "code.bin")}))
                    cache = ws.kernel_cache(m.path, spec_dir / "numba") if m.kernel else ws.warm_cache
                    outcome, secs, tail = ws.pytest(tests, ws.env(cache, spec), _time_limit(cold))
                finally:
                    shutil.rmtree(spec_dir, ignore_errors=True)
                outcome = {"passed": "survived", "failed": "killed"}.get(outcome, outcome)
                if outcome == "survived" and m.key in equivalents:
                    outcome = "equivalent"
                log(f"  {outcome:10s} {secs:5.0f} s  {m.describe()}")
                with lock:
                    results.append({**dataclasses.asdict(m), "key": m.key, "outcome": outcome,
                                    "seconds": round(secs, 1), "test": tail if outcome == "killed" else ""})
                    report["modules"][path] = _tally(results, tests, everything, sample, cold, t0)
                    if checkpoint is not None:
                        checkpoint(report)

            report["modules"][path] = _tally(results, tests, everything, sample, cold, t0)
            with ThreadPoolExecutor(max_workers=jobs) as pool:
                list(pool.map(one, enumerate(sample)))
            report["modules"][path] = _tally(results, tests, everything, sample, cold, t0)
    return report


def _tally(results: list[dict], tests: list[str], everything: list[Mutant], sample: list[Mutant], cold: float,
           t0: float) -> dict:
    """One module's entry of the report: counts, kill rate, survivors, every result in source order."""
    results = sorted(results, key=lambda r: (r["line"], r["index"], r["choice"]))
    counts = {k: sum(r["outcome"] == k for r in results) for k in ("killed", "timeout", "survived", "equivalent")}
    live = len(results) - counts["equivalent"]
    return {
        "tests": tests, "mutants_total": len(everything), "sampled": len(sample), "mutants": len(results),
        "not_run": len(sample) - len(results), **counts,
        "kill_rate": (counts["killed"] + counts["timeout"]) / live if live else None,
        "baseline_seconds": round(cold, 1), "seconds": round(time.perf_counter() - t0, 1),
        "survivors": [Mutant(**{f.name: r[f.name] for f in dataclasses.fields(Mutant)}).describe()
                      for r in results if r["outcome"] == "survived"],
        "results": results,
    }


def _summary(report: dict) -> str:
    lines = [f"seed {report['seed']}, at most {report['max_mutants']} mutants per module, {report['date']}",
             (f"{'module':42s} {'mutants':>7s} {'killed':>6s} {'timeout':>7s} {'survived':>8s} {'equiv':>5s} "
              f"{'kill rate':>9s} {'not run':>7s}")]
    for path, r in report["modules"].items():
        rate = "-" if r["kill_rate"] is None else f"{100 * r['kill_rate']:.1f}%"
        lines.append(f"{path:42s} {r['mutants']:7d} {r['killed']:6d} {r['timeout']:7d} {r['survived']:8d} "
                     f"{r['equivalent']:5d} {rate:>9s} {r['not_run']:7d}")
        lines.extend(f"    survived: {s}" for s in r["survivors"])
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m experiments.mutate --module PATH [--module PATH ...]``."""
    p = argparse.ArgumentParser(prog="python -m experiments.mutate", description=__doc__.splitlines()[0])
    p.add_argument("--module", action="append", required=True, metavar="PATH",
                   help=f"module to mutate, repeatable; one of: {', '.join(TEST_MAP)}")
    p.add_argument("--max-mutants", type=int, default=None, metavar="N",
                   help="sample at most N mutants per module (default: all)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    p.add_argument("--jobs", type=int, default=1, help="mutants run at once (default 1)")
    p.add_argument("--list", action="store_true", help="list the mutants and exit, running nothing")
    p.add_argument("--survivors-of", type=Path, default=None, metavar="JSON",
                   help="run only the mutants that survived in this earlier report (same --seed and --max-mutants)")
    p.add_argument("--time-budget", type=float, default=None, metavar="SECONDS",
                   help="per module, start no mutant after this many seconds (the rest are reported as not run)")
    p.add_argument("--out", type=Path, default=None, metavar="JSON",
                   help="write the full report here (rewritten after every mutant)")
    args = p.parse_args(argv)
    unknown = [m for m in args.module if m not in TEST_MAP]
    if unknown:
        p.error(f"--module {unknown[0]}: no tests mapped; allowed: {', '.join(TEST_MAP)}")
    if args.max_mutants is not None and args.max_mutants < 1:
        p.error(f"--max-mutants must be >= 1, got {args.max_mutants}")
    if args.jobs < 1:
        p.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.list:
        for path in args.module:
            for m in mutants_of(path):
                print(m.describe(), "(fresh numba cache)" if m.kernel else "")
        return 0
    only = None
    if args.survivors_of is not None:
        earlier = json.loads(args.survivors_of.read_text())["modules"]
        only = {r["key"] for m in earlier.values() for r in m["results"] if r["outcome"] == "survived"}
    def save(report):
        if args.out is not None:
            args.out.write_text(json.dumps(report, indent=1) + "\n")

    report = run(args.module, max_mutants=args.max_mutants, seed=args.seed, jobs=args.jobs, only=only,
                 budget=args.time_budget, checkpoint=save, log=lambda s: print(s, file=sys.stderr, flush=True))
    save(report)
    print(_summary(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
