"""The goalgrasp command as a user runs it: outputs, placement, errors, nothing half-written."""

import math

import numpy as np
import pytest
import trimesh

from goalgrasp.cli import main


def test_pose_writes_a_body_facing_the_object(anny_body, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["pose", "--object", "bottle", "--object-position", "1.0", "0.5", "0.75",
               "--object-yaw", "30", "--start-position", "0", "0.5", "--out", str(out)])
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == ["body.ply", "object.ply", "pose.npz",
                                                     "scene.glb"]
    body = trimesh.load(out / "body.ply", process=False)
    obj = trimesh.load(out / "object.ply", process=False)
    assert abs(body.vertices[:, 2].min()) < 1e-4                 # soles on the ground
    assert abs(obj.vertices[:, 2].min() - 0.75) < 1e-4           # object bottom at z = 0.75
    assert np.allclose(obj.vertices[:, :2].mean(0), [1.0, 0.5], atol=0.03)
    pose = np.load(out / "pose.npz")
    assert np.allclose(pose["translation"][:2], [0.0, 0.5], atol=1e-5)
    assert str(pose["body_model"]) == "anny"
    # Facing +x (towards the object): the head's front is on the +x side of its back.
    back, front = body.vertices[anny_body.regions.head_pair.numpy()]
    assert math.degrees(math.atan2(front[1] - back[1], front[0] - back[0])) == pytest.approx(
        0.0, abs=5.0)
    scene = trimesh.load(out / "scene.glb")
    assert len(scene.geometry) == 2
    assert "wrote" in capsys.readouterr().out


def test_unknown_object_lists_the_builtins(tmp_path, capsys):
    rc = main(["pose", "--object", "teapot", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "unknown object 'teapot'" in err and "mug" in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_millimetre_mesh_is_named_and_nothing_is_written(tmp_path, capsys):
    mesh = trimesh.creation.cylinder(radius=40.0, height=120.0)   # a can in millimetres
    path = tmp_path / "can.stl"
    mesh.export(path)
    out = tmp_path / "o"
    assert main(["pose", "--object", str(path), "--out", str(out)]) == 2
    assert "millimetres" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())
    assert main(["pose", "--object", str(path), "--object-units", "mm", "--out", str(out)]) == 0


def test_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["pose", "--object", "mug", "--out", str(blocker / "sub")]) == 2
    assert "cannot write to output folder" in capsys.readouterr().err


def test_info_lists_backends(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "anny" in out and "smplx" in out and "torch" in out


def test_grasp_writes_a_shipped_gnet_grasp_of_the_object(anny_body, tmp_path, capsys):
    from goalgrasp.motion import load_motion

    out = tmp_path / "g"
    assert main(["grasp", "--object", "bottle", "--object-position", "0.5", "0.2", "0.75",
                 "--out", str(out), "--quiet"]) == 0
    motion = load_motion(out / "grasp.npz")
    assert motion.num_frames == 1 and (out / "grasp.glb").stat().st_size > 10_000
    hand = motion.vertices[0, motion.right_hand_vertex_ids]
    centre = motion.object_vertices.mean(0)
    # The right hand is at the object (within a hand's length of its centre), not elsewhere.
    assert float(np.linalg.norm(hand.mean(0) - centre)) < 0.2
    assert main(["grasp", "--samples", "0", "--out", str(tmp_path / "bad")]) == 2
    assert "--samples" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").iterdir())


def test_generate_rejects_bad_formats_before_any_work(tmp_path, capsys):
    assert main(["generate", "--formats", "npz,avi", "--out", str(tmp_path / "a")]) == 2
    assert "avi" in capsys.readouterr().err
    assert main(["generate", "--formats", "amass", "--out", str(tmp_path / "b")]) == 2
    assert "--body smplx" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_corpus_motions_needs_a_grasp_corpus(tmp_path, capsys):
    assert main(["corpus", "motions", "--grasps", str(tmp_path / "none"), "--n", "2",
                 "--out", str(tmp_path / "m"), "--workers", "1"]) == 2
    assert "goalgrasp corpus grasps" in capsys.readouterr().err


@pytest.mark.parametrize("flags, message", [
    (["--object-position", "0.6", "0", "2.8"], "out of a standing person's reach"),
    (["--object-position", "0.6", "0", "-0.2"], "under the floor"),
    (["--object-position", "0.6", "0", "nan"], "finite"),
    (["--start-position", "9", "0"], "0.3-6.0 m"),
    (["--start-position", "nan", "0"], "finite"),
])
def test_generate_bad_placements_are_one_line_errors(anny_body, tmp_path, capsys, flags,
                                                     message):
    out = tmp_path / "o"
    assert main(["generate", "--object", "mug", *flags, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("support, faces", [("table", 12), ("none", 0), ("box:1.0,0.6,0.75", 12),
                                            ("mesh", 12)])
def test_grasp_takes_each_support_form_and_writes_it(anny_body, tmp_path, support, faces):
    import trimesh

    from goalgrasp.motion import load_motion

    mesh = support == "mesh"
    if mesh:
        support = str(tmp_path / "bench.obj")
        trimesh.creation.box((1.0, 0.6, 0.75)).export(support)
    out = tmp_path / "g"
    assert main(["grasp", "--object", "bottle", "--object-position", "0.5", "0.0", "0.75",
                 "--no-refine", "--support", support, "--out", str(out), "--quiet"]) == 0
    motion = load_motion(out / "grasp.npz")
    assert motion.support_faces.shape == (faces, 3) and motion.support_faces.dtype == np.int32
    if faces:
        assert motion.support_vertices[:, 2].max() == pytest.approx(0.75, abs=1e-5)
        # The support is under the bottle; a table or box leaves the (-x) side free.
        assert motion.support_vertices[:, 0].min() < 0.5 < motion.support_vertices[:, 0].max()
        assert mesh or motion.translation[0, 0] < motion.support_vertices[:, 0].min()


@pytest.mark.parametrize("support", ["box:1,1", "shelf", "box:1,0.6,0.5"])
def test_bad_supports_are_one_line_errors(anny_body, tmp_path, capsys, support):
    out = tmp_path / "o"
    assert main(["grasp", "--object", "mug", "--support", support, "--no-refine",
                 "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "support" in err
    assert not out.exists() or not any(out.iterdir())


def test_an_object_wider_than_a_hand_is_refused(anny_body, tmp_path, capsys):
    import trimesh

    path = tmp_path / "crate.obj"
    trimesh.creation.box((0.4, 0.3, 0.3)).export(path)
    for command in ("grasp", "generate"):
        out = tmp_path / command
        assert main([command, "--object", str(path), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "0.300 m across" in err and "one hand" in err
        assert not out.exists() or not any(out.iterdir())


def test_help_is_quick_to_build_and_complete():
    """Asking one command for help imports neither torch nor another command's code, and
    every command still answers with its own options."""
    import subprocess
    import sys

    code = ("import sys\nfrom goalgrasp.cli import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print('TORCH' if 'torch' in sys.modules else 'NO-TORCH')\n")
    for words, option in ((["--help"], "evaluate"), (["generate", "--help"], "--support"),
                          (["corpus", "make", "--help"], "--validation-share")):
        out = subprocess.run([sys.executable, "-c", code, *words], capture_output=True,
                             text=True, check=True).stdout
        assert option in out and out.strip().endswith("NO-TORCH"), words
    for words, option in ((["train", "mnet", "--help"], "--epochs"),
                          (["evaluate", "--help"], "--max-objects")):
        out = subprocess.run([sys.executable, "-c", code, *words], capture_output=True,
                             text=True, check=True).stdout
        assert option in out, words


class _Stop(Exception):
    """Raised by a stand-in to end a command once it has seen its arguments."""


@pytest.mark.parametrize("flags", [[], ["--body", "smplx", "--smplx-model", "model.npz"]])
def test_generate_gnet_solver_reaches_the_pipeline(monkeypatch, tmp_path, flags):
    import goalgrasp.cli_retarget
    import goalgrasp.pipeline
    import goalgrasp.retarget.generate

    seen = {}

    def stand_in(*args, **kwargs):
        seen.update(kwargs)
        raise _Stop

    monkeypatch.setattr(goalgrasp.pipeline, "generate", stand_in)
    monkeypatch.setattr(goalgrasp.retarget.generate, "generate_smplx", stand_in)
    monkeypatch.setattr(goalgrasp.cli_retarget, "_smplx_body", lambda args: (None, None, "male"))
    with pytest.raises(_Stop):
        main(["generate", "--gnet-solver", "adam", "--out", str(tmp_path / "o"), *flags])
    assert seen["gnet_refine_config"].solver == "adam"
    seen.clear()
    with pytest.raises(_Stop):  # without the flag the pipeline keeps the model's own settings
        main(["generate", "--out", str(tmp_path / "o"), *flags])
    assert "gnet_refine_config" not in seen


def test_grasp_gnet_solver_reaches_the_refinement(anny_body, monkeypatch, tmp_path):
    import goalgrasp.goal_grasp

    solvers = []
    real = goalgrasp.goal_grasp.refine_grasps

    def recording(*args, **kwargs):
        solvers.append(args[8].solver)  # the config, after the body's inputs
        return real(*args, **kwargs)

    monkeypatch.setattr(goalgrasp.goal_grasp, "refine_grasps", recording)
    assert main(["grasp", "--object", "mug", "--gnet-solver", "adam", "--out",
                 str(tmp_path / "g"), "--quiet"]) == 0
    assert main(["grasp", "--object", "mug", "--out", str(tmp_path / "h"), "--quiet"]) == 0
    assert solvers == ["adam", "lm"]  # the flag, then the default
    with pytest.raises(SystemExit) as exit_:  # argparse names the choices
        main(["generate", "--object", "mug", "--gnet-solver", "sgd", "--out", str(tmp_path)])
    assert exit_.value.code == 2
