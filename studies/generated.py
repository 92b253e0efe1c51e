"""Generated blocks of the docs: a study writes its table between two markers of a
markdown file and its figures to a JSON file beside it."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def write_block(path: Path, begin: str, end: str, text: str) -> None:
    """Put text between the markers begin and end of path (which must have both)."""
    doc = Path(path).read_text()
    if begin not in doc or end not in doc:
        raise ValueError(f"{path} has no markers {begin!r} ... {end!r}")
    head, rest = doc.split(begin, 1)
    Path(path).write_text(f"{head}{begin}\n{text}\n{end}{rest.split(end, 1)[1]}")


def read_block(path: Path, begin: str, end: str) -> str:
    """The text between the markers (stripped)."""
    return Path(path).read_text().split(begin, 1)[1].split(end, 1)[0].strip()


def publish(result: dict, text: str, json_path: Path, docs: Path | None, begin: str,
            end: str) -> None:
    """Write a study's figures to json_path and its table into docs' block."""
    Path(json_path).write_text(json.dumps(result, indent=1) + "\n")
    if docs:
        write_block(docs, begin, end, text)


def run_study(compute, markdown, json_path: Path, docs: Path | None, begin: str,
              end: str) -> int:
    """A study's command: result = compute(), published; one line on bad input."""
    try:
        result = compute()
        publish(result, markdown(result), json_path, docs, begin, end)
    except (OSError, ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(markdown(result))
    return 0


def study_parser(name: str, doc: str, json_name: str) -> argparse.ArgumentParser:
    """The command line every generated study shares: `python -m studies.NAME`,
    --docs (the file whose block it rewrites), --json (its figures, default
    docs/JSON_NAME) and --workers; the study adds its own arguments."""
    p = argparse.ArgumentParser(prog=f"python -m studies.{name}",
                                description=doc.split("\n")[0])
    p.add_argument("--docs", type=Path, default=None, help="rewrite this file's block")
    p.add_argument("--json", type=Path, default=Path("docs") / json_name,
                   help=f"where the figures go (docs/{json_name})")
    p.add_argument("--workers", type=int, default=2, help="runs at once (2)")
    return p
