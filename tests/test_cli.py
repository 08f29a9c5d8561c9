"""The handoverkit command: help that teaches, one-line errors, exit code 2."""

import json
import re
import subprocess
import sys

import pytest

from handoverkit import __version__
from handoverkit.cli import main


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for sub in ("run", "bench", "learn", "list"):
        assert re.search(rf"\b{sub}\b", out)


@pytest.mark.parametrize("sub", ["run", "bench", "learn", "list"])
def test_each_subcommand_has_help(sub, capsys):
    with pytest.raises(SystemExit) as exc:
        main([sub, "--help"])
    assert exc.value.code == 0
    assert len(capsys.readouterr().out) > 200  # a description, not just usage


def test_version(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert __version__ in capsys.readouterr().out


def test_learn_fluid_without_demonstrations_is_exit_2_without_a_result(tmp_path, capsys):
    assert main(["learn", "fluid", "--out", str(tmp_path / "m")]) == 2
    captured = capsys.readouterr()
    assert "--demos" in captured.err
    assert captured.out == ""
    assert "Traceback" not in captured.err
    argv = ["learn", "fluid", "--demos", str(tmp_path / "none"), "--out", str(tmp_path), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and err.count("\n") == 1  # a missing folder: one line


def test_errors_are_one_line_and_exit_2(tmp_path, capsys):
    assert main(["run", "nowhere"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "valid scenarios" in err
    assert main(["run", "r2h", "--config", str(tmp_path / "missing.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nhand = 'octopus'\n")
    assert main(["run", "r2h", "--config", str(bad)]) == 2
    assert "hand" in capsys.readouterr().err
    assert main(["run", "r2h", "--object", "anvil"]) == 2
    assert "bottle" in capsys.readouterr().err  # lists the valid objects


def test_list_shows_every_registry(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    words = ("scenarios", "controllers", "objects", "profiles", "threshold", "bottle")
    for word in (*words, "r2h", "h2r", "r2r", "h2h"):
        assert word in out


def test_an_unwritable_output_folder_is_a_clear_error_before_the_trial(capsys):
    assert main(["run", "r2h", "--quiet", "--out", "/proc/forbidden"]) == 2
    err = capsys.readouterr().err
    assert "cannot write" in err and "/proc/forbidden" in err
    assert "Traceback" not in err


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["r2r", "h2h"])
def test_new_pairings_run_as_json(tmp_path, scenario):
    out = tmp_path / scenario
    cmd = [sys.executable, "-m", "handoverkit.cli", "run", scenario, "--seed", "0", "--json"]
    proc = subprocess.run(
        [*cmd, "--quiet", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout)
    assert metrics["success"] is True
    assert json.loads((out / "metrics.json").read_text()) == metrics
    assert (out / "trial.mcap").stat().st_size > 0 and (out / "timeline.png").exists()


@pytest.mark.slow
def test_notes_print_verbatim(tmp_path, capsys):
    """A note's brackets are text, not console markup (``handoverkit[video]`` stays whole)."""
    pytest.importorskip("mujoco")
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        expect = "pip install 'handoverkit[video]'"
    else:  # pragma: no cover - with the video extra: a written video or a GL note
        expect = "video"
    assert main(["run", "r2h", "--video", "--quiet", "--out", str(tmp_path)]) == 0
    out = " ".join(capsys.readouterr().out.split())  # undo the console's line wrapping
    assert expect in out
