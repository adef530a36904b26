"""The README's commands are the contract with a new user; keep them and CI in step."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```\n(bash tools/setup.sh[^\n]*)\n```", text)


def test_readme_has_the_two_commands_and_ci_runs_both():
    """CI runs the README's two commands as they stand, in order, each on a line of its own,
    and checks the design folder the first one writes before the tests."""
    cmds = _readme_commands()
    assert len(cmds) == 2, cmds
    setup_and_run, test = cmds
    assert "vdbmold design data/" in setup_and_run
    model = re.search(r"design (data/\S+)", setup_and_run).group(1)
    assert (ROOT / model).exists()
    assert "pytest" in test
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert setup_and_run in lines and test in lines
    out = re.search(r" -o (\S+)", setup_and_run).group(1)
    check = f".venv/bin/python .ci/check_design.py {out}"
    assert lines.index(setup_and_run) < lines.index(check) < lines.index(test)
    assert (ROOT / ".ci" / "check_design.py").exists()


def test_readme_picture_exists():
    text = (ROOT / "README.md").read_text()
    for img in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (ROOT / img).exists(), img


def test_openvdb_is_imported_in_one_module_only():
    hits = [
        p.relative_to(ROOT).as_posix()
        for p in (ROOT / "vdbmold").rglob("*.py")
        if re.search(r"^\s*(import|from)\s+(py)?openvdb\b", p.read_text(), re.M)
    ]
    assert hits == ["vdbmold/io/vdb.py"]


def test_numba_flags_live_in_config():
    for p in (ROOT / "vdbmold").rglob("*.py"):
        if p.name == "config.py":
            continue
        text = p.read_text()
        assert "fastmath=" not in text and "cache=" not in text, p
        for m in re.finditer(r"@n?jit\(([^)]*)\)", text):
            assert m.group(1).startswith("**"), (p, m.group(0))


def _lock():
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version and re.fullmatch(r"[A-Za-z0-9._-]+", name), line
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def test_the_environment_is_the_lock():
    """tools/setup.sh installs exactly requirements.lock: every package of the environment is
    pinned there, at the version installed (vdbmold itself aside)."""
    import os
    from importlib import metadata

    import pytest

    if os.environ.get("VDBMOLD_LOCKING"):
        pytest.skip("tools/lock.sh runs the suite on a fresh environment that is not the lock yet")
    pins = _lock()
    installed = {re.sub(r"[-_.]+", "-", d.metadata["Name"]).lower(): d.version for d in metadata.distributions()}
    installed.pop("vdbmold", None)
    assert {"numpy", "scipy", "numba", "trimesh", "manifold3d", "gudhi", "pip", "setuptools"} <= set(pins)
    assert installed == pins


def test_readme_says_how_to_refresh_the_lock():
    text = (ROOT / "README.md").read_text()
    assert "requirements.lock" in text and "bash tools/lock.sh" in text
    assert (ROOT / "tools" / "lock.sh").exists()


def test_the_scripts_import_names_that_exist():
    """The Python that tools/*.sh and .ci/run run inline imports modules and names that exist (a
    move of a module must move these lines too)."""
    import importlib
    import importlib.util

    scripts = [*sorted((ROOT / "tools").glob("*.sh")), ROOT / ".ci" / "run"]
    found = 0
    for script in scripts:
        for mod, names in re.findall(r"from (vdbmold[\w.]*) import ([\w, ]+)", script.read_text()):
            m = importlib.import_module(mod)
            for name in names.split(","):
                assert hasattr(m, name.strip()) or importlib.util.find_spec(f"{mod}.{name.strip()}"), (
                    script,
                    mod,
                    name,
                )
            found += 1
    assert found >= 2
