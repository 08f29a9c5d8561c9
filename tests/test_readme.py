"""The README's two commands are the ones CI and users run."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _commands() -> list[str]:
    return re.findall(r"^    \$ (.+)$", (ROOT / "README.md").read_text(), flags=re.M)


def test_readme_starts_with_install_and_run_then_install_and_test():
    cmds = _commands()
    assert len(cmds) >= 2
    main_job, tests = cmds[0], cmds[1]
    assert "pip install ." in main_job and "handoverkit run" in main_job
    assert "pip install" in tests and "pytest" in tests


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    # .ci/run extracts the first README command that runs pytest and executes it verbatim.
    assert "pytest" in ci and "README.md" in ci
    first_pytest = next(c for c in _commands() if "pytest" in c)
    assert first_pytest == _commands()[1]
