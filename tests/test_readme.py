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


def test_readme_quick_start_runs():
    """The README's Python quick start runs as printed (the default env, the cascade by name)."""
    import re

    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "the README has a Python quick start"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102
    assert namespace["truncated"] and abs(namespace["info"]["force"]) > 0


def test_readme_is_a_front_door():
    assert len((ROOT / "README.md").read_bytes()) <= 12 * 1024


def test_nothing_points_outside_the_project():
    """README, docs and package files carry what they rely on: no path into a ../shared folder."""
    roots = ["README.md", "docs", "mr_env", "controllers", "agents", "mrdamper", "benchmarks"]
    files = [p for r in roots for p in ([ROOT / r] if (ROOT / r).is_file() else (ROOT / r).rglob("*"))]
    text = [p for p in files if p.is_file() and p.suffix in (".md", ".py", ".json", ".yml", ".txt", ".toml")]
    assert len(text) > 50
    assert [str(p.relative_to(ROOT)) for p in text if "../shared" in p.read_text(errors="replace")] == []
