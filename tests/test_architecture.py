"""The package's layering: no module imports from a layer above its own.

The order of the layers is written once, in the README's "Architecture" section (a fenced block
of ``LEVEL  MODULE ...`` rows); this test reads it from there and walks every import of every
module in ``goalgrasp/`` (imports inside functions included).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "goalgrasp"
MAX_LINES = 500


def read_layers(readme: Path = ROOT / "README.md") -> dict[str, int]:
    """Top-level unit of ``goalgrasp`` (subpackage or module name) -> its layer number."""
    text = readme.read_text(encoding="utf-8")
    section = text.split("## Architecture", 1)
    if len(section) != 2:
        raise ValueError("README.md has no '## Architecture' section")
    block = re.search(r"```text\n(.*?)```", section[1], re.S)
    if block is None:
        raise ValueError("README.md's Architecture section has no ```text block of layers")
    layers: dict[str, int] = {}
    for line in block.group(1).splitlines():
        row = re.match(r"\s*(\d+)\s+(.*)", line)
        if row is None:
            continue
        names = re.sub(r"\(.*?\)", "", row.group(2)).split()
        for name in names:
            layers[name.strip(",").removesuffix("/").removesuffix(".py")] = int(row.group(1))
    return layers


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, root: Path = ROOT) -> set[str]:
    """Every ``goalgrasp...`` module that ``path`` imports, at any depth of the file (for
    ``from M import n``, both ``M`` and ``M.n``: ``n`` may be a module)."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.update(f"{target}.{a.name}" for a in node.names)
            if target != "goalgrasp":  # `from goalgrasp import body` imports body, not __init__
                found.add(target)
    return {m for m in found if m == "goalgrasp" or m.startswith("goalgrasp.")}


def unit_of(module: str, layers: dict[str, int]) -> str:
    """The layer unit of a module: ``goalgrasp.refine.gnet_refine`` -> ``refine``."""
    parts = module.split(".")
    if len(parts) == 1:
        return "__init__"
    return parts[1] if parts[1] in layers else module.split(".", 1)[1]


def sources() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_layers_are_read_from_the_readme():
    layers = read_layers()
    assert layers["body"] < layers["objects"] < layers["features"] < layers["models"]
    assert layers["refine"] < layers["pipeline"] < layers["data"] < layers["synth"]
    assert layers["train"] < layers["evaluate"] < layers["cli"]


def test_every_module_has_a_layer():
    layers = read_layers()
    missing = sorted({unit_of(module_name(p), layers) for p in sources()} - set(layers))
    assert not missing, f"modules with no layer in README.md's Architecture section: {missing}"


def test_no_module_imports_from_a_higher_layer():
    layers = read_layers()
    upward = []
    for path in sources():
        own = unit_of(module_name(path), layers)
        for other in sorted({unit_of(t, layers) for t in imported_modules(path)}):
            if other in layers and own in layers and layers[other] > layers[own]:
                upward.append(f"{module_name(path)} (layer {layers[own]}) imports {other} "
                              f"(layer {layers[other]})")
    assert not upward, "imports from a higher layer:\n" + "\n".join(upward)


def test_inference_imports_neither_training_sets_nor_training_code():
    layers = read_layers()
    inference = [p for p in sources()
                 if layers.get(unit_of(module_name(p), layers), 99) <= layers["pipeline"]]
    assert inference
    bad = sorted({f"{module_name(p)} imports goalgrasp.{unit_of(t, layers)}" for p in inference
                  for t in imported_modules(p)
                  if t.startswith(("goalgrasp.data", "goalgrasp.train"))})
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("path", sources(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_over_500_lines(path):
    lines = len(path.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{path.relative_to(ROOT)} has {lines} lines (at most {MAX_LINES})"


def test_the_checker_sees_an_upward_import(tmp_path):
    """The walker itself: a relative and a function-level import are both found."""
    pkg = tmp_path / "goalgrasp" / "body"
    pkg.mkdir(parents=True)
    src = pkg / "x.py"
    src.write_text("from ..refine import foot_contact\n"
                   "def f():\n    import goalgrasp.train.loop\n", encoding="utf-8")
    found = imported_modules(src, root=tmp_path)
    assert found == {"goalgrasp.refine", "goalgrasp.refine.foot_contact", "goalgrasp.train.loop"}
    layers = {"body": 1, "refine": 6, "train": 12}
    assert {unit_of(m, layers) for m in found} == {"refine", "train"}
