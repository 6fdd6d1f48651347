"""Print pip constraints pinning every dependency to its lower bound in pyproject.toml.

CI's second job installs the package under these constraints, so the lower
bounds are versions the code is shown to work with, not guesses.
"""

import re
import sys
import tomllib
from pathlib import Path

project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
for requirement in project["dependencies"] + project["optional-dependencies"]["test"]:
    match = re.fullmatch(r"([A-Za-z0-9_.-]+)\s*>=\s*([0-9][0-9.]*)(,.*)?", requirement)
    if match is None:
        sys.exit(f"min_versions: {requirement!r} has no '>=' lower bound")
    print(f"{match[1]}=={match[2]}")
