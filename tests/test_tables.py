"""Tables of measured figures are generated from committed JSON (``mrdamper tables``), never typed by hand."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from mrdamper import table_catalogue, tables
from mrdamper.cli import main

ROOT = Path(__file__).resolve().parents[1]
#: a table outside a generated block must say why its numbers are not measurements
NOT_MEASURED = "<!-- figures: not measured"


def test_every_generated_table_agrees_with_its_json():
    pages = tables.pages()
    assert {p.name for p in pages} >= {"README.md", "environment.md", "controllers.md", "rl.md", "identification.md"}
    assert "evaluate-rmse" in tables.table_names((ROOT / "README.md").read_text())
    assert tables.check(pages) == []


def test_no_hand_typed_table_of_figures():
    """A Markdown table with digits outside a generated block is a hand-typed figure unless marked as not
    measured (parameters, settings)."""
    offenders = []
    for page in tables.pages():
        text = tables.BLOCK.sub("", page.read_text())
        lines = text.splitlines()
        for i, line in enumerate(lines):
            first_row = line.startswith("|") and (i == 0 or not lines[i - 1].startswith("|"))
            if not first_row:
                continue
            block = []
            for ln in lines[i:]:
                if not ln.startswith("|"):
                    break
                block.append(ln)
            number = re.compile(r"(?<![\w./-])\d+(?:\.\d+)?")  # a figure, not a name like SB3 or eq. 3's "3"
            data = [ln for ln in block[2:] if number.search(re.sub(r"`[^`]*`", "", ln))]
            marked = any(NOT_MEASURED in ln for ln in lines[max(0, i - 3) : i])
            if data and not marked:
                offenders.append(f"{page.name}:{i + 1}: {block[0][:80]}")
    assert offenders == []


def test_a_hand_edit_fails_the_check_and_regenerating_fixes_it(tmp_path: Path, capsys):
    page = tmp_path / "README.md"
    good = (ROOT / "README.md").read_text()
    # the first figure of the headline table, whatever it is, edited by hand
    edited = re.sub(r"(<!-- table:evaluate-rmse -->\n(?:.*\n){2}\| [^|]+\| )(\d+\.\d)", r"\g<1>999.9", good, count=1)
    assert edited != good
    page.write_text(edited)
    problems = tables.check([page])
    assert len(problems) == 1 and "table 'evaluate-rmse' differs from docs/results/evaluate.json" in problems[0]
    assert main(["tables", "--check", str(page)]) == 1
    assert "evaluate-rmse" in capsys.readouterr().err
    assert main(["tables", str(page)]) == 0  # regenerate
    assert tables.check([page]) == []


def test_a_json_without_provenance_or_an_unknown_table_is_a_clear_error(tmp_path: Path):
    (tmp_path / "docs" / "results").mkdir(parents=True)
    src = json.loads((ROOT / "docs/results/evaluate.json").read_text())
    del src["provenance"], src["meta"]
    (tmp_path / "docs/results/evaluate.json").write_text(json.dumps(src))
    page = tmp_path / "x.md"
    page.write_text("<!-- table:evaluate-rmse -->\n<!-- /table -->\n")
    with pytest.raises(ValueError, match=r"no command, date, machine in its 'provenance'"):
        tables.regenerate(page.read_text(), page, root=tmp_path)
    with pytest.raises(ValueError, match=r"unknown table 'nope'; known: .*evaluate-rmse"):
        tables.regenerate("<!-- table:nope -->\n<!-- /table -->\n", page, root=tmp_path)
    shutil.copy(ROOT / "docs/results/evaluate.json", tmp_path / "docs/results/evaluate.json")
    out = tables.regenerate(page.read_text(), page, root=tmp_path)
    first = json.loads((ROOT / "docs/results/evaluate.json").read_text())["results"][0]  # the first scenario, cascade
    assert f"| {first['scenario']} | {first['rmse']:.1f} |" in out and " by `mrdamper evaluate" in out


def test_register_table_and_markdown_errors():
    with pytest.raises(ValueError, match="already registered"):
        table_catalogue.register_table("table1", "docs/results/table1.json")(lambda d: ([], []))
    with pytest.raises(ValueError, match="2 columns"):
        tables.markdown(["a", "b"], [["1"]])
    assert tables.markdown(["a", "b"], [["x|y", "1"]]) == "| a | b |\n| --- | ---: |\n| x\\|y | 1 |"
