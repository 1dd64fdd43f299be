"""The object catalogue: built-in names, gso: sources, mesh paths and folders, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import trimesh

from goalgrasp.objects import (
    BUILTIN_OBJECTS,
    GSO_DIR_ENV,
    MESH_SUFFIXES,
    builtin_pool,
    find_gso_dir,
    is_mesh_file,
    list_folder,
    list_gso_objects,
    list_mesh_folder,
    load_pool_object,
    load_source,
)


def _box(path: Path, extents=(0.05, 0.06, 0.07)) -> Path:
    trimesh.creation.box(extents=extents).export(path)
    return path


def _one_line(info: pytest.ExceptionInfo) -> str:
    text = str(info.value)
    assert "\n" not in text, text
    return text


def test_the_suffixes_are_the_union_trimesh_reads():
    assert set(MESH_SUFFIXES) == {".obj", ".ply", ".glb", ".gltf", ".stl", ".off"}
    assert MESH_SUFFIXES[0] == ".ply"                       # the GSO layout is tried first


def test_builtins_by_name_and_source():
    assert load_source("mug").name == "mug"
    assert load_source("builtin:bowl").source == "builtin:bowl"
    assert load_source("builtin:mug", name="other").name == "mug"      # built-ins keep theirs
    assert [e.source for e in builtin_pool()] == [f"builtin:{n}" for n in BUILTIN_OBJECTS]
    assert load_pool_object(builtin_pool()[0]).name == BUILTIN_OBJECTS[0]


def test_unknown_names_give_one_line_errors_listing_the_builtins():
    with pytest.raises(ValueError) as info:
        load_source("teapot")
    text = _one_line(info)
    assert "unknown object 'teapot'" in text and "mug" in text
    with pytest.raises(ValueError) as info:
        load_source("builtin:spoon")
    assert "unknown built-in object 'spoon'" in _one_line(info) and "mug" in str(info.value)
    with pytest.raises(FileNotFoundError) as info:                      # a path, not a name
        load_source("meshes/teapot.obj")
    assert "does not exist" in _one_line(info)


def test_mesh_paths(tmp_path: Path):
    path = _box(tmp_path / "block.ply")
    assert load_source(path).name == "block"
    assert load_source(str(path), name="brick").name == "brick"
    with pytest.raises(ValueError, match="units='cm'"):               # units reach the loader
        load_source(_box(tmp_path / "big.stl", (5.0, 6.0, 7.0)))
    assert load_source(tmp_path / "big.stl", units="cm").extents.max() == pytest.approx(0.07)


def test_folder_of_meshes_with_suffix_case(tmp_path: Path):
    _box(tmp_path / "BOX.OBJ")
    _box(tmp_path / "a.Stl")
    (tmp_path / "notes.txt").write_text("not a mesh")
    (tmp_path / "folder.ply").mkdir()                                   # a folder, not a mesh
    entries = list_mesh_folder(tmp_path)
    assert [(e.name, e.path.name) for e in entries] == [("BOX", "BOX.OBJ"), ("a", "a.Stl")]
    assert entries[0].source == str(tmp_path / "BOX.OBJ")
    assert list_folder(tmp_path) == entries
    assert is_mesh_file(tmp_path / "BOX.OBJ") and not is_mesh_file(tmp_path / "folder.ply")
    assert not is_mesh_file(tmp_path / "missing.ply")
    assert load_pool_object(entries[0]).name == "BOX"
    assert load_source(entries[0].source).name == "BOX"               # a pool source resolves


def test_empty_and_missing_folders(tmp_path: Path):
    assert list_mesh_folder(tmp_path) == []
    with pytest.raises(ValueError) as info:
        list_folder(tmp_path)
    text = _one_line(info)
    assert "no mesh files (.ply .obj .glb .gltf .stl .off)" in text
    assert text.endswith("pass a folder of mesh files or a GSO folder (with index.json).")
    with pytest.raises(ValueError, match="; pass a grasp corpus.$"):
        list_folder(tmp_path, hint="pass a grasp corpus")
    with pytest.raises(ValueError) as info:
        list_folder(tmp_path / "nowhere")
    assert "is not a folder" in _one_line(info)


def _gso_folder(root: Path) -> Path:
    _box(root / "present.ply", (0.05, 0.05, 0.1))
    _box(root / "too_big.ply", (0.5, 0.5, 0.5))
    index = [
        {"name": "present", "extents": [0.05, 0.05, 0.1], "watertight": True},
        {"name": "missing", "extents": [0.05, 0.05, 0.1], "watertight": True},
        {"name": "too_big", "extents": [0.5, 0.5, 0.5], "watertight": True},
    ]
    (root / "index.json").write_text(json.dumps(index))
    return root


def test_gso_index_keeps_hand_sized_objects_with_meshes(tmp_path: Path):
    root = _gso_folder(tmp_path)
    pool = list_gso_objects(root)
    assert [(e.source, e.name) for e in pool] == [("gso:present", "present")]
    assert load_pool_object(pool[0]).name == "present"
    assert list_folder(root) == pool                                    # index.json: a GSO folder
    with pytest.raises(FileNotFoundError, match="no GSO index"):
        list_gso_objects(tmp_path / "nowhere")
    (root / "index.json").write_text('{"name": 1}')
    with pytest.raises(ValueError) as info:
        list_gso_objects(root)
    assert "expected a JSON list of objects" in _one_line(info)


def test_gso_sources(tmp_path: Path, monkeypatch):
    monkeypatch.delenv(GSO_DIR_ENV, raising=False)
    root = _gso_folder(tmp_path)
    _box(root / "other.obj")                                            # any suffix is found
    assert load_source("gso:present", gso_dir=root).name == "present"
    assert load_source("gso:other", name="Other", gso_dir=root).name == "Other"
    with pytest.raises(ValueError) as info:
        load_source("gso:present")
    assert f"pass gso_dir=... or set ${GSO_DIR_ENV}" in _one_line(info)
    with pytest.raises(FileNotFoundError) as info:
        load_source("gso:present", gso_dir=tmp_path / "missing")
    assert "does not exist" in _one_line(info)
    with pytest.raises(FileNotFoundError) as info:
        load_source("gso:absent", gso_dir=root)
    assert "no mesh for 'gso:absent'" in _one_line(info) and ".gltf" in str(info.value)
    monkeypatch.setenv(GSO_DIR_ENV, str(root))
    assert load_source("gso:present").name == "present"


def test_find_gso_dir(tmp_path: Path, monkeypatch):
    monkeypatch.delenv(GSO_DIR_ENV, raising=False)
    corpus, gso = tmp_path / "corpus", tmp_path / "gso"
    (corpus / "grasps" / "train").mkdir(parents=True)
    gso.mkdir()
    assert find_gso_dir(corpus / "grasps" / "train") is None
    (corpus / "config.json").write_text(json.dumps({"objects": str(gso)}))
    assert find_gso_dir(corpus / "grasps" / "train") == str(gso)       # two parents up
    assert find_gso_dir(corpus, tmp_path / "given") == str(tmp_path / "given")
    monkeypatch.setenv(GSO_DIR_ENV, str(tmp_path / "env"))
    assert find_gso_dir(corpus) == str(tmp_path / "env")
    (corpus / "config.json").write_text("not json")
    monkeypatch.delenv(GSO_DIR_ENV)
    assert find_gso_dir(corpus) is None


def test_the_shared_gso_folder(gso_dir: Path):
    pool = list_folder(gso_dir)
    assert len(pool) > 100 and all(e.source.startswith("gso:") for e in pool)
    obj = load_source(pool[0].source, gso_dir=gso_dir)
    assert obj.name == pool[0].name and 0.02 <= float(obj.extents.max()) <= 0.3
