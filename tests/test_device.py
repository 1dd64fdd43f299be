"""``--device cpu|cuda|auto`` and ``device=`` (issue 16, item 3).

On a machine without a GPU the CUDA end-to-end test skips; the rest runs on the CPU:
the names and their errors, the commands with ``cpu`` and ``auto``, ``cuda`` refused in one line
with nothing written, and an audit of the generation path (:mod:`tests.device_audit`): every
tensor it makes takes the device of its inputs (the exceptions listed with their reasons), and
no optimisation loop reads a value back to the host in its iterations.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from goalgrasp._device import DEFAULT_DEVICE, resolve_device
from goalgrasp.cli import main
from goalgrasp.model_cache import cached_models
from goalgrasp.motion import load_motion
from goalgrasp.objects import ObjectSurface, builtin_object
from goalgrasp.objects.support import make_support
from goalgrasp.refine.foot_contact import FootPlantConfig, plant_feet
from goalgrasp.refine.gnet_refine import GNetRefineConfig, refine_grasps
from goalgrasp.refine.hand_contact import FingerSettleConfig, settle_fingers
from goalgrasp.refine.mnet_refine import MNetRefineConfig, refine_motions
from goalgrasp.rollout import RolloutConfig
from tests.device_audit import DeviceAudit, in_modules

pytestmark = pytest.mark.usefixtures("one_thread")

HAS_CUDA = torch.cuda.is_available()
#: Cheap generation: no refinements, a one-second roll-out.
FAST = {"refine": False, "rollout_config": RolloutConfig(max_seconds=1.0)}
#: The modules generation runs through (paths under goalgrasp/).
GENERATION = ("pipeline.py", "rollout.py", "goal_grasp.py", "model_cache.py", "hands.py",
              "refine/", "body/", "objects/", "features/", "models/")

#: Factory calls without ``device=`` that generation makes on purpose, with why.
ALLOWED_FACTORIES = {
    "body/anny_body.py::blendshape_coefficients":
        "anny's phenotype mapping runs on its shared CPU float64 model (kept out of .to() on "
        "purpose); the (B, K) coefficients go to the shape's device; once per rest(), outside "
        "every loop",
    "body/roles.py::ids": "joint-role index lists made into tensors; callers move them with "
                          ".to(device) before their loops",
    "body/roles.py::mask": "the same, as a boolean mask",
    "body/roles.py::mirror": "the same: each joint's mirror twin (left-hand generation)",
    "body/limits.py::_build": "joint-limit frames: built on the CPU in float64 once per body, "
                              "dtype and device, then moved (joint_limits caches them)",
    "body/limits.py::_neutral": "the same build",
    "body/limits.py::_directions": "the same build",
    "objects/surface.py::__init__": "a mesh's host arrays become module buffers; the owner moves "
                                    "the module (GoalGraspModel.object_data: .to(device))",
    "objects/posed.py::__getitem__": "host bookkeeping: which Python surface objects an index "
                                     "selects (the poses are indexed on their device)",
    "goal_grasp.py::_decode": "GNet's latent draws come from a CPU generator on every device "
                              "(a seed gives the same draws everywhere), moved once",
}
#: Lines allowed to read a value back in every iteration of an optimisation loop (a
#: convergence test, say), with why. None today.
STOP_TESTS: dict[str, str] = {}
#: Sites that read values back only on the CPU path (no device to wait for there), with why.
CPU_ONLY = {
    "objects/surface.py::_knn": "on the CPU the nearest search points come from a SciPy "
                                "KD-tree on host arrays; on a GPU the dense search "
                                "(_knn_dense) runs instead",
    "_checks.py::check_finite": "ObjectSurface checks its query points are finite on the CPU "
                                "only (on a GPU the check would wait at every query)",
    "refine/mnet_lm.py::_gather_rows": "the MNet LM prunes the support rows to those near the "
                                       "support on the CPU only (a GPU keeps them all)",
    "refine/mnet_lm.py::solve": "the MNet LM skips the hinge re-solve when no hinge is crossed "
                                "on the CPU only (a GPU always re-solves)",
}


def test_device_names_resolve(monkeypatch):
    assert resolve_device("cpu") == torch.device("cpu") == resolve_device(None)
    assert DEFAULT_DEVICE == "cpu" and resolve_device(torch.device("cpu")).type == "cpu"
    assert resolve_device("auto").type == ("cuda" if HAS_CUDA else "cpu")
    with pytest.raises(ValueError, match="device must be one of cpu, cuda, auto") as err:
        resolve_device("tpu")
    assert "\n" not in str(err.value)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(ValueError, match="no CUDA GPU.*pass --device cpu") as err:
        resolve_device("cuda")
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="no CUDA GPU"):
        resolve_device("cuda:0")


def test_the_model_cache_keys_on_the_device(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    gnet, mnet, body = cached_models("anny", device="cpu")
    assert gnet.device.type == mnet.device.type == body.device.type == "cpu"
    again = cached_models("anny", device=torch.device("cpu"))
    assert again[0] is gnet and again[2] is body
    assert cached_models("anny", device="auto")[0] is gnet  # auto is the CPU here
    with pytest.raises(ValueError, match="no CUDA GPU"):
        cached_models("anny", device="cuda")


def _fast_generate(monkeypatch, seen):
    """Make the commands' generate cheap and record the device it was given."""
    import goalgrasp.pipeline as pipeline

    original = pipeline.generate

    @functools.wraps(original)
    def fast(*args, **kwargs):
        seen.append(resolve_device(kwargs.get("device")))
        return original(*args, **{**kwargs, **FAST})

    monkeypatch.setattr(pipeline, "generate", fast)


@pytest.mark.parametrize("device", ["cpu", "auto"])
def test_generate_runs_on_the_named_device_through_the_cli(anny_body, tmp_path, monkeypatch,
                                                           device):
    seen: list[torch.device] = []
    _fast_generate(monkeypatch, seen)
    out = tmp_path / "out"
    assert main(["generate", "--object", "mug", "--start-position", "0.0", "0.0",
                 "--formats", "npz", "--device", device, "--out", str(out), "--quiet"]) == 0
    assert seen == [torch.device("cuda", 0) if device == "auto" and HAS_CUDA
                    else torch.device("cpu")]
    motion = load_motion(out / "motion.npz")
    assert isinstance(motion.vertices, np.ndarray) and motion.num_frames > 1
    assert np.isfinite(motion.vertices).all()


@pytest.mark.parametrize("command", [
    ["generate", "--object", "mug"],
    ["grasp", "--object", "mug"],
    ["evaluate", "--objects", "mug", "--heights", "0.8", "--distances", "0.5", "1.5"],
    ["corpus", "grasps", "--n", "1"],
    ["corpus", "motions", "--grasps", "GRASPS", "--n", "1"],
], ids=lambda c: " ".join(c[:2]))
def test_cuda_without_a_gpu_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch,
                                                           command):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    (tmp_path / "grasps" / "grasps" / "train").mkdir(parents=True)
    command = [str(tmp_path / "grasps") if c == "GRASPS" else c for c in command]
    out = tmp_path / "out"
    assert main([*command, "--device", "cuda", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no CUDA GPU" in err and "--device cpu" in err
    assert not out.exists()


def test_models_on_one_device_and_device_on_another_are_refused(anny_body):
    from goalgrasp.pipeline import _given_device

    gnet, mnet, body = cached_models("anny")
    assert _given_device(body, gnet, mnet, None).type == "cpu"
    assert _given_device("anny", None, None, None).type == "cpu"
    from goalgrasp.goal_grasp import GoalGraspModel

    # A GNet on another device, as _given_device sees one (only its device is read).
    fake = type("OnMeta", (GoalGraspModel,), {"device": torch.device("meta"),
                                              "__init__": lambda self: None})()
    with pytest.raises(ValueError, match="gnet is on meta, not on device cpu"):
        _given_device("anny", fake, None, "cpu")


def test_the_gpu_nearest_face_search_finds_what_the_cpu_one_does(monkeypatch):
    obj = builtin_object("mug")
    surface = ObjectSurface.from_object(obj)
    gen = torch.Generator().manual_seed(0)
    centre = torch.as_tensor(obj.vertices.mean(0), dtype=torch.float32)
    points = (torch.rand(600, 3, generator=gen) - 0.5) * 0.3 + centre
    cpu = surface.nearest(points)
    monkeypatch.setattr(ObjectSurface, "dense_search", True)
    with DeviceAudit() as audit:
        dense = surface.nearest(points)
    assert torch.allclose(dense.signed_distances, cpu.signed_distances, atol=1e-6)
    # Equal distances; where two faces tie to 1e-8 m either nearest point will do.
    assert torch.allclose(dense.points, cpu.points, atol=1e-4)
    reads = in_modules(audit.syncs, ("objects/", "_checks.py"))
    assert set(reads) <= set(CPU_ONLY), f"host reads in the GPU search: {sorted(reads)}"


@pytest.fixture(scope="module")
def scene(anny_body):
    """A GNet grasp (unrefined) and a short roll-out of the mug on a table, on the CPU."""
    from goalgrasp.objects import place_object
    from goalgrasp.pipeline import generate

    gnet, mnet, body = cached_models("anny")
    obj = builtin_object("mug")
    position = (0.6, 0.0, 0.8)
    placed = place_object(obj, position, 0.0)
    support = make_support("table", placed, np.array([0.0, 0.0]))
    grasps = gnet.sample(obj, position, 0.0, start_position=(0.0, 0.0), n=1, seed=0,
                         refine=False)
    motion = generate(obj, position, start_position=(0.0, 0.0), progress=False, **FAST)[0]
    return dict(gnet=gnet, body=body, obj=obj, grasps=grasps, motion=motion,
                support=support.signed_distance)


def _stages(scene) -> dict:
    """The four optimisations as ``name -> run(iterations)``, each on fixed inputs (made here
    once, by the stage before it), so that only the iteration count changes between runs."""
    body, g, m = scene["body"], scene["grasps"], scene["motion"]
    surface, sup = scene["gnet"].refine_surface(scene["obj"]), scene["support"]

    def gnet_refine(iterations, solver="adam"):
        return refine_grasps(body, g.network_rotations, g.network_translation, g.shape,
                             g.hand_offsets, g.head_direction, surface, g.object_poses,
                             GNetRefineConfig(solver=solver, iterations=iterations,
                                              lm_iterations=iterations), support=sup)

    grasp = gnet_refine(3)
    rot, trans = torch.as_tensor(m.rotations)[None], torch.as_tensor(m.translation)[None]
    lengths = torch.tensor([m.num_frames])

    def mnet_refine(iterations, solver="adam"):
        cfg = MNetRefineConfig(solver=solver, iterations=iterations, lm_iterations=iterations)
        return refine_motions(body, rot, trans, lengths, g.shape, grasp.rotations,
                              grasp.translation, cfg, support=sup)

    ref = mnet_refine(3)
    return {
        "gnet_refine": gnet_refine,
        "gnet_refine_lm": lambda iterations: gnet_refine(iterations, "lm"),
        "finger_settling": lambda iterations: settle_fingers(
            body, grasp.rotations, grasp.translation, g.shape, surface, g.object_poses,
            FingerSettleConfig(solver="adam", iterations=iterations)),
        "finger_settling_lm": lambda iterations: settle_fingers(
            body, grasp.rotations, grasp.translation, g.shape, surface, g.object_poses,
            FingerSettleConfig(lm_iterations=iterations)),
        "mnet_refine": mnet_refine,
        "mnet_refine_lm": lambda iterations: mnet_refine(iterations, "lm"),
        "foot_planting": lambda iterations: plant_feet(
            body, ref.rotations, ref.translation, g.shape, 30.0,
            FootPlantConfig(solver="adam", iterations=iterations), lengths=ref.lengths,
            support=sup),
        "foot_planting_lm": lambda iterations: plant_feet(
            body, ref.rotations, ref.translation, g.shape, 30.0,
            FootPlantConfig(lm_iterations=iterations), lengths=ref.lengths, support=sup),
    }


def test_every_tensor_generation_makes_follows_its_inputs_device(scene):
    from goalgrasp.pipeline import generate

    with DeviceAudit() as audit:
        generate(scene["obj"], (0.6, 0.0, 0.8), start_position=(0.0, 0.0), samples=2,
                 progress=False, hand="left", **FAST)
        generate(scene["obj"], (0.6, 0.0, 0.8), start_position=(0.0, 0.0), progress=False,
                 **FAST)
        for run in _stages(scene).values():
            run(2)
    made = in_modules(audit.factories, GENERATION)
    unexplained = sorted(set(made) - set(ALLOWED_FACTORIES))
    assert not unexplained, ("tensors made without device= on the generation path (pass the "
                             "inputs' device, or list the site with its reason): "
                             f"{unexplained}")


@pytest.mark.parametrize("stage", ["gnet_refine", "gnet_refine_lm", "finger_settling",
                                   "finger_settling_lm", "mnet_refine", "mnet_refine_lm",
                                   "foot_planting", "foot_planting_lm"])
def test_no_optimisation_loop_reads_values_back_per_iteration(scene, stage, monkeypatch):
    # The GPU's nearest-face search, here on the CPU (the CPU's own one de-duplicates).
    monkeypatch.setattr(ObjectSurface, "dense_search", True)
    run = _stages(scene)[stage]
    counts = []
    for iterations in (1, 3):
        with DeviceAudit() as audit:
            run(iterations)
        counts.append(in_modules(audit.syncs, (*GENERATION, "_checks.py")))
    grows = sorted(f"{site} ({counts[0][site]} -> {counts[1][site]})"
                   for site in set(counts[0]) | set(counts[1])
                   if counts[1][site] > counts[0][site] and site not in STOP_TESTS
                   and site not in CPU_ONLY)
    assert not grows, ("host reads (.item(), .cpu(), bool(tensor), nonzero, ...) repeated in "
                       f"every iteration, 1 -> 3 iterations: {grows}")


@pytest.mark.skipif(not HAS_CUDA, reason="no CUDA GPU on this machine (torch.cuda."
                    "is_available() is False); the CUDA path runs where there is one")
def test_generate_end_to_end_on_cuda(anny_body):
    from goalgrasp.pipeline import generate

    small = dict(progress=False, start_position=(0.0, 0.0), samples=2,
                 gnet_refine_config=GNetRefineConfig(solver="adam", iterations=20),
                 refine_config=MNetRefineConfig(iterations=20),
                 plant_config=FootPlantConfig(iterations=20))
    motions = generate("mug", (0.6, 0.0, 0.8), device="cuda", **small)
    cpu = generate("mug", (0.6, 0.0, 0.8), device="cpu", **small)
    assert len(motions) == 2
    for m, c in zip(motions, cpu, strict=True):
        assert isinstance(m.vertices, np.ndarray) and isinstance(m.rotations, np.ndarray)
        assert np.isfinite(m.vertices).all() and m.grasp_frame == m.num_frames - 1
        # The same seed, the same start: the same first frame on either device.
        assert np.abs(m.vertices[0] - c.vertices[0]).max() < 1e-3
    gnet, mnet, body = cached_models("anny", device="cuda")
    assert gnet.device.type == mnet.device.type == body.device.type == "cuda"
    with DeviceAudit() as audit:
        generate("mug", (0.6, 0.0, 0.8), device="cuda", **small)
    unexplained = sorted(set(in_modules(audit.factories, GENERATION)) - set(ALLOWED_FACTORIES))
    assert not unexplained
