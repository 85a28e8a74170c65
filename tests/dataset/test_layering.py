"""`joulepath.dataset` sits below the simulator and learning: reading a dataset loads neither."""

from __future__ import annotations

import subprocess
import sys


def test_dataset_imports_no_physics_learning_or_search():
    code = (
        "import sys, joulepath.dataset as d; d.read_dataset; d.dataset_terrain; "
        "print(' '.join(sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'torch', 'onnxruntime') "
        "or m.split('.')[:2] in (['joulepath', p] for p in ('sim', 'models', 'planning', 'evaluation', 'cli', "
        "'features')))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == []
