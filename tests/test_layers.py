"""The package's layers: each wing's public names resolve, and the contract in pyproject.toml catches violations.

``make test`` runs ``lint-imports`` on the tree itself; here it runs on a scratch copy of the package with a
deliberate violation, to show that the contract is not one that every tree keeps.
"""

from __future__ import annotations

import importlib
import os
import re
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"
WINGS = ("core", "motion", "verify", "execution", "execution.sim", "experiments", "io")


@pytest.mark.parametrize("wing", WINGS)
def test_every_public_name_of_a_wing_resolves_inside_it(wing):
    package = importlib.import_module(f"smores_cli.{wing}")
    assert package.__all__, "a wing names what the others may use"
    for name in package.__all__:
        value = getattr(package, name)
        if isinstance(value, types.ModuleType):
            home = value.__name__
        elif isinstance(value, (type, types.FunctionType)):
            home = value.__module__
        else:
            continue  # a constant or an alias (a tuple, a type union): it resolved, which is what matters
        assert home.startswith(f"smores_cli.{wing.split('.')[0]}"), f"{wing}.{name} comes from {home}"
    assert set(dir(package)) >= set(package.__all__)
    with pytest.raises(AttributeError):
        package.no_such_name  # noqa: B018 - the attribute access is the test


def test_importing_a_wing_loads_none_of_its_modules():
    """The wings' names are lazy: ``from smores_cli.core import Face`` must not pull scipy in (start-up time)."""
    code = ("import sys; from smores_cli.core import Face; import smores_cli.io, smores_cli.execution; "
            "print(' '.join(sorted(m for m in sys.modules if m.startswith(('scipy', 'jsonschema', 'pybullet', "
            "'smores_cli.core.assignment', 'smores_cli.io.files')))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.split() == []


def _lint(tmp_path: Path, path: str, old: str, new: str) -> subprocess.CompletedProcess:
    """``lint-imports`` on a copy of the package in which ``path`` has ``old`` replaced by ``new``."""
    shutil.copytree(ROOT / "smores_cli", tmp_path / "smores_cli", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / "smores_cli" / path
    text = target.read_text()
    assert old in text
    target.write_text(text.replace(old, new, 1))
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    return subprocess.run([str(LINT_IMPORTS), "--no-cache"], check=False, cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=300)


def test_the_contract_holds_on_an_unchanged_copy(tmp_path):
    r = _lint(tmp_path, "core/geometry.py", "import numpy as np\n", "import numpy as np\n")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout


@pytest.mark.parametrize("path, new, broken", [
    # the core reaching up into the command line
    ("core/geometry.py", "import numpy as np\n\nfrom smores_cli import cli  # noqa\n", "Layers"),
    # the checker reaching into the router it is meant to be independent of
    ("verify/checking.py", "import numpy as np\n\nfrom smores_cli.motion import choreograph  # noqa\n",
     "The plan checker sees only the core"),
    # a wing importing another wing's module instead of its public names
    ("motion/staging.py", "import numpy as np\n\nfrom smores_cli.core.model import Topology  # noqa\n",
     "core is imported through its __init__"),
    # the pure core reading a file format
    ("core/geometry.py", "import numpy as np\n\nimport yaml  # noqa\n", "The core is pure"),
])
def test_a_violation_breaks_the_contract(tmp_path, path, new, broken):
    r = _lint(tmp_path, path, "import numpy as np\n", new)
    assert r.returncode != 0
    text = " ".join(r.stdout.split())  # contract names may wrap
    at = text.index(broken)
    verdicts = re.compile(r"(KEPT|BROKEN)")
    assert verdicts.search(text, at).group(1) == "BROKEN", r.stdout
