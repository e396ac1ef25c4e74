"""The onboard packages (protocol, control, bridge) carry no lab: no import statement of the
emulator, the lab tools (harness, world generator, baselines, metrics, plots, demo), the
benchmarks or matplotlib anywhere in them (also not inside functions), and importing every
onboard module loads none of those. protocol/ stays sans-I/O: no serial, socket, select,
threading or time.sleep."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ONBOARD = ("protocol", "control", "bridge")
LAB_ROOTS = {"sim_firmware", "bench", "matplotlib", "tests"}
PROTOCOL_FORBIDDEN = {"serial", "socket", "select", "threading", "asyncio", "selectors"}


def _modules(pkg: str) -> list[tuple[str, Path]]:
    out = []
    for path in sorted((REPO / pkg).rglob("*.py")):
        rel = path.relative_to(REPO).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out.append((".".join(parts), path))
    return out


def _imports(path: Path, module: str) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import statement in the file."""
    tree = ast.parse(path.read_text(), str(path))
    pkg = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - (node.level - 1)]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            out.append((node.lineno, name))
            out += [(node.lineno, f"{name}.{a.name}") for a in node.names]
    return out


def test_onboard_sources_import_no_lab() -> None:
    bad = []
    for pkg in ONBOARD:
        for module, path in _modules(pkg):
            for line, name in _imports(path, module):
                if name.split(".")[0] in LAB_ROOTS:
                    bad.append(f"{path.relative_to(REPO)}:{line}: {name}")
    assert not bad, "onboard code imports the lab:\n" + "\n".join(bad)


def test_protocol_is_sans_io() -> None:
    bad = []
    for module, path in _modules("protocol"):
        for line, name in _imports(path, module):
            if name.split(".")[0] in PROTOCOL_FORBIDDEN or name == "time.sleep":
                bad.append(f"{path.relative_to(REPO)}:{line}: {name}")
        if "time.sleep" in path.read_text():
            bad.append(f"{path.relative_to(REPO)}: calls time.sleep")
    assert not bad, "protocol/ does I/O:\n" + "\n".join(bad)


def test_importing_every_onboard_module_loads_no_lab() -> None:
    mods = [m for pkg in ONBOARD for m, _ in _modules(pkg) if not m.endswith("__main__")]
    code = (
        "import importlib, json, sys\n"
        f"for m in {mods!r}:\n"
        "    importlib.import_module(m)\n"
        f"roots = {sorted(LAB_ROOTS)!r}\n"
        "print(json.dumps(sorted(n for n in sys.modules if n.split('.')[0] in roots)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert loaded == [], f"importing the onboard packages loaded {loaded}"
    assert len(mods) > 30  # the walk really found the packages
