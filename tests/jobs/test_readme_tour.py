"""The README's Python tour runs as written, on a copy of the scenarios in a fresh folder."""

import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _tour() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python block"
    return blocks[0]


def test_the_tour_uses_the_public_api():
    """The tour starts from `import waterborne as wb`: the names a notebook needs are top-level."""
    assert _tour().startswith("import waterborne as wb")


@pytest.mark.slow
def test_readme_python_tour_runs(tmp_path, monkeypatch, capsys):
    """Every line of the tour executes; its simulation writes the documented folder."""
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios")
    monkeypatch.chdir(tmp_path)
    exec(compile(_tour(), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "optimal" in out and "dppf-ata-fast" in out
    assert (tmp_path / "out" / "los" / "metrics.json").is_file()


def test_public_names_resolve_without_loading_solvers():
    """`import waterborne` is cheap (no numpy, no solver) and every name in __all__ resolves."""
    import subprocess
    import sys

    code = ("import sys, waterborne as wb; assert 'numpy' not in sys.modules and 'osqp' not in sys.modules; "
            "[getattr(wb, n) for n in wb.__all__]; print('ok')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
