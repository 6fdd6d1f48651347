"""The command line fixes numpy's and OpenBLAS's CPU dispatch before numpy is imported, keeping a user's setting."""

import os
import subprocess
import sys
from pathlib import Path

from radiometry import cpu_dispatch

ROOT = Path(__file__).resolve().parents[2]


def test_pin_sets_the_installed_numpys_avx512_names_and_blas_core(monkeypatch):
    import numpy as np

    monkeypatch.delitem(sys.modules, "numpy")  # as in the command line, before numpy is imported
    grouped = tuple(int(x) for x in np.__version__.split(".")[:2]) >= (2, 4)
    names = cpu_dispatch.AVX512_FEATURES["grouped" if grouped else "named"]
    env = {}
    assert cpu_dispatch.pin_numeric_dispatch(env, cpu_flags={"sse2", "avx", "avx2", "fma"})
    assert env == {"NPY_DISABLE_CPU_FEATURES": names, "OPENBLAS_CORETYPE": "Haswell"}
    # Without AVX2 and FMA the Haswell kernels would not run: OpenBLAS keeps its own choice.
    env = {}
    assert cpu_dispatch.pin_numeric_dispatch(env, cpu_flags={"sse2", "avx"})
    assert env == {"NPY_DISABLE_CPU_FEATURES": names}
    user = {"NPY_DISABLE_CPU_FEATURES": "X86_V3", "OPENBLAS_CORETYPE": "Sandybridge"}
    assert cpu_dispatch.pin_numeric_dispatch(user, cpu_flags={"avx2", "fma"})
    assert user == {"NPY_DISABLE_CPU_FEATURES": "X86_V3", "OPENBLAS_CORETYPE": "Sandybridge"}


def test_pin_after_numpy_is_imported_changes_nothing():
    import numpy  # noqa: F401

    env = {}
    assert cpu_dispatch.pin_numeric_dispatch(env, cpu_flags={"avx2", "fma"}) is False
    assert env == {}


def test_command_line_pins_before_numpy_and_numpy_accepts_the_names():
    code = ("import os, sys; from radiometry.cli import main; rc = main(['list']); "
            "print(os.environ.get('NPY_DISABLE_CPU_FEATURES'))")
    env = {k: v for k, v in os.environ.items() if k not in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE")}
    env["PYTHONPATH"] = str(ROOT)
    # -W error::ImportWarning: numpy warns (ImportWarning) about a feature name it does not dispatch.
    out = subprocess.run([sys.executable, "-W", "error::ImportWarning", "-c", code], env=env, check=True,
                         capture_output=True, text=True, timeout=120)
    assert out.stdout.strip().splitlines()[-1] in cpu_dispatch.AVX512_FEATURES.values()
    assert out.stderr == ""
