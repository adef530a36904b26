"""The README's commands are the contract with a new user; keep them and CI in step."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```\n(bash tools/setup.sh[^\n]*)\n```", text)


def test_readme_has_the_two_commands_and_ci_runs_the_test_one():
    cmds = _readme_commands()
    assert len(cmds) == 2, cmds
    setup_and_run, test = cmds
    assert "vdbmold design data/" in setup_and_run
    model = re.search(r"design (data/\S+)", setup_and_run).group(1)
    assert (ROOT / model).exists()
    assert "pytest" in test
    assert test in (ROOT / ".ci" / "run").read_text()


def test_readme_picture_exists():
    text = (ROOT / "README.md").read_text()
    for img in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (ROOT / img).exists(), img


def test_openvdb_is_imported_in_one_module_only():
    hits = [p.relative_to(ROOT).as_posix() for p in (ROOT / "vdbmold").rglob("*.py")
            if re.search(r"^\s*(import|from)\s+(py)?openvdb\b", p.read_text(), re.M)]
    assert hits == ["vdbmold/vdb.py"]


def test_numba_flags_live_in_config():
    for p in (ROOT / "vdbmold").rglob("*.py"):
        if p.name == "config.py":
            continue
        text = p.read_text()
        assert "fastmath=" not in text and "cache=" not in text, p
        for m in re.finditer(r"@n?jit\(([^)]*)\)", text):
            assert m.group(1).startswith("**"), (p, m.group(0))
