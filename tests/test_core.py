"""The core helpers: atomic writes and the settings dataclasses' dict round trip."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import pytest

from goalgrasp._atomic import atomic_path
from goalgrasp._config import DictConfig


def test_atomic_path_replaces_the_file_whole(tmp_path):
    target = tmp_path / "index.json"
    target.write_text("old")
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp != target
        tmp.write_text("new")
        assert target.read_text() == "old"  # untouched until the block ends
    assert target.read_text() == "new"
    assert oct(os.stat(target).st_mode & 0o777) == oct(0o644)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["index.json"]


@pytest.mark.parametrize("existing", [True, False])
def test_atomic_path_on_failure_keeps_the_old_file_and_leaves_no_temporary(tmp_path, existing):
    target = tmp_path / "shard.npz"
    if existing:
        target.write_text("old")
    with pytest.raises(RuntimeError, match="disk full"), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert (target.read_text() == "old") if existing else not target.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == (["shard.npz"] if existing else [])


def test_atomic_path_on_interrupt_removes_the_temporary(tmp_path):
    with pytest.raises(KeyboardInterrupt), atomic_path(tmp_path / "a.txt") as tmp:
        tmp.write_text("x")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


@dataclass
class _Settings(DictConfig):
    width: int = 256
    rate: float = 1e-3
    layers: list[int] = field(default_factory=lambda: [1, 2])
    name: str = "gnet"


def test_dict_config_round_trip():
    config = _Settings(width=64, rate=0.5, layers=[3], name="x")
    data = config.to_dict()
    assert data == {"width": 64, "rate": 0.5, "layers": [3], "name": "x"}
    assert _Settings.from_dict(data) == config
    assert _Settings.from_dict({}) == _Settings()  # missing keys take the defaults
    data["layers"].append(9)
    assert config.layers == [3]  # to_dict copies


def test_dict_config_rejects_unknown_fields_by_name():
    with pytest.raises(ValueError, match=r"unknown _Settings fields \['depth'\]; known: "):
        _Settings.from_dict({"width": 1, "depth": 2})


def test_import_goalgrasp_is_light_and_its_public_names_load_on_use():
    import subprocess
    import sys

    code = ("import sys, goalgrasp; assert 'torch' not in sys.modules, 'torch imported'; "
            "from goalgrasp import generate, Motion, create_body; "
            "assert generate.__module__ == 'goalgrasp.pipeline'; "
            "assert 'generate' in dir(goalgrasp); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-500:]
    import goalgrasp

    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        goalgrasp.nothing  # noqa: B018
