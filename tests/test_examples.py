"""Examples are run by the test suite, so they never rot."""

import runpy
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(path, capsys):
    module = runpy.run_path(str(path), run_name="example")
    metrics = module["main"]()
    assert metrics["success"] is True
    assert "success=True" in capsys.readouterr().out
