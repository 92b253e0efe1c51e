"""studies.generated: a study's table between two markers of a doc, its figures
in a JSON file; a new study is one module that hands run_study its compute and
markdown, and nothing else changes."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from studies.generated import read_block, write_block

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- BEGIN toy -->", "<!-- END toy -->"

TOY_STUDY = '''"""A toy study: the squares of 1..n."""
import sys
from functools import partial
from pathlib import Path

from studies.generated import run_study

BEGIN, END = "<!-- BEGIN toy -->", "<!-- END toy -->"


def compute(n):
    return {"squares": [k * k for k in range(1, n + 1)]}


def markdown(result):
    return "| k^2 |\\n|---|\\n" + "\\n".join(f"| {q} |" for q in result["squares"])


if __name__ == "__main__":
    doc, out = Path(sys.argv[1]), Path(sys.argv[2])
    sys.exit(run_study(partial(compute, 3), markdown, out, doc, BEGIN, END))
'''


def test_a_new_study_is_one_module(tmp_path):
    """A module of its own, run with python -m, writes its block and its JSON; the
    block is the markdown of the JSON (the check every generated table has)."""
    (tmp_path / "toy_study.py").write_text(TOY_STUDY)
    doc = tmp_path / "doc.md"
    doc.write_text(f"# Doc\n\n{BEGIN}\nold\n{END}\n\nafter\n")
    env = {"PYTHONPATH": f"{tmp_path}:{ROOT}", "PATH": "/usr/bin:/bin"}
    done = subprocess.run([sys.executable, "-m", "toy_study", str(doc),
                           str(tmp_path / "t.json")],
                          cwd=tmp_path, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    sys.path.insert(0, str(tmp_path))
    try:
        import toy_study
    finally:
        sys.path.remove(str(tmp_path))
    result = json.loads((tmp_path / "t.json").read_text())
    assert result == {"squares": [1, 4, 9]}
    assert read_block(doc, BEGIN, END) == toy_study.markdown(result)
    assert doc.read_text().endswith(f"{END}\n\nafter\n") and "old" not in doc.read_text()


def test_a_doc_without_the_markers_is_refused_in_one_line(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text("no markers\n")
    with pytest.raises(ValueError) as e:
        write_block(doc, BEGIN, END, "x")
    assert str(e.value) == f"{doc} has no markers {BEGIN!r} ... {END!r}"
    assert doc.read_text() == "no markers\n"
