"""The README's set-up commands stay true: CI runs exactly the README's test command."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    lines = (ROOT / "README.md").read_text().splitlines()[:40]
    return [ln.strip() for ln in lines if ln.strip().startswith("pip install")]


def test_readme_starts_with_two_setup_commands():
    cmds = _readme_commands()
    assert len(cmds) >= 2, "README must start with the main-job and the test command"
    assert any("mrdamper" in c for c in cmds), "one command runs the main job"
    assert any("pytest" in c for c in cmds), "one command runs the tests"


def test_ci_runs_exactly_the_readme_test_command():
    test_cmd = next(c for c in _readme_commands() if "pytest" in c)
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_cmd in [ln.strip() for ln in ci]


def test_readme_main_job_is_the_evaluation():
    main = next(c for c in _readme_commands() if "mrdamper" in c)
    assert "mrdamper evaluate" in main
