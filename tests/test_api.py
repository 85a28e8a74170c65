"""The top-level API: the README's Python example runs, and every advertised name resolves."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import joulepath

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_example() -> str:
    text = README.read_text(encoding="utf-8")
    m = re.search(r"<!-- readme-python-example[^>]*-->\s*```python\n(.*?)```", text, re.S)
    assert m, "README lost its Python example"
    return m.group(1)


def test_readme_python_example_runs_and_plans_a_verified_path(tmp_path):
    proc = subprocess.run([sys.executable, "-c", readme_example()], capture_output=True, text=True, cwd=tmp_path,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    found, predicted, length = re.search(r"^(True|False) (-?[\d.]+) J over ([\d.]+) m$", proc.stdout, re.M).groups()
    assert found == "True" and float(length) >= 5.0  # at least the straight-line distance (3,3) → (8,5) less tol.
    simulated = float(re.search(r"^simulated: (-?[\d.]+) J$", proc.stdout, re.M).group(1))
    assert simulated > 0 and abs(float(predicted) - simulated) < 0.5 * simulated  # the model predicts the physics


def test_every_advertised_name_resolves_and_import_stays_light():
    for name in joulepath.__all__:
        assert getattr(joulepath, name) is not None, name
    proc = subprocess.run([sys.executable, "-c", "import sys, joulepath; print(sorted(m for m in ('torch', 'mujoco')"
                           " if m in sys.modules))"], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"


def test_all_lists_exactly_the_lazy_names():
    assert set(joulepath.__all__) == {*joulepath._API, *joulepath._RENAMED, "__version__"}
