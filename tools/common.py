"""What the benchmark tools share: where the shared test meshes are, and how a tool puts its
table into a document without touching the prose around it.

The shared meshes (catalog.json and meshes/) are found as tests/conftest.py finds them: in
$VDBMOLD_SHARED/data, by default the folder `shared` beside the repository.
"""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VDBMOLD_SHARED", ROOT.parent / "shared"))
DATA = SHARED / "data"
MESHES = DATA / "meshes"
CATALOG = DATA / "catalog.json"


def require_meshes() -> None:
    """Exit with one line when the shared meshes are not there."""
    if not MESHES.is_dir():
        sys.exit(f"the shared test meshes are not at {MESHES}: set VDBMOLD_SHARED to the folder that holds data/")


def write_table(path: Path, tool: str, lines: list[str]) -> None:
    """Put a tool's table (markdown lines) into the document at `path`, between the markers
    `<!-- table: TOOL -->` and `<!-- end of table -->`: the text around them stays; a document
    without them gets the table at its end."""
    begin, end = f"<!-- table: {tool} -->", "<!-- end of table -->"
    table = "\n".join([begin, *lines, end])
    old = path.read_text() if path.exists() else ""
    if begin in old and end in old[old.index(begin) :]:
        i = old.index(begin)
        j = old.index(end, i) + len(end)
        text = old[:i] + table + old[j:]
    else:
        text = old + ("\n" if old else "") + table + "\n"
    path.write_text(text)
