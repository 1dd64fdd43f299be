"""The Anny pack: the same data and phenotype model as anny's, rebuilt when damaged, and a
generating process that never imports anny, roma or torch._dynamo."""

import subprocess
import sys

import torch

from goalgrasp.body import anny_pack
from goalgrasp.body.anny_body import ANNY_RIG, PHENOTYPES, load_anny_model


def _phenotypes() -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    random = torch.rand(16, len(PHENOTYPES), generator=g, dtype=torch.float64)
    edges = torch.tensor([[0.0] * 6, [1.0] * 6, [0.5, 2 / 3, 0.5, 0.5, 0.5, 0.5],
                          [1.0, 0.0, 0.0, 1.0, 0.25, 0.75]], dtype=torch.float64)
    return torch.cat([random, edges])


def test_coefficients_equal_annys(anny_body):
    model = load_anny_model(ANNY_RIG)
    shape = _phenotypes()
    empty = shape.new_zeros(len(shape), 0)
    ref = model._get_phenotype_blendshape_coefficients(shape, empty, empty)
    ours = anny_pack.phenotype_coefficients(anny_pack.load_pack(ANNY_RIG), shape)
    assert ours.shape == ref.shape
    assert float((ours - ref).abs().max()) < 1e-12


def test_pack_holds_annys_tensors(anny_body):
    model = load_anny_model(ANNY_RIG)
    pack = anny_pack.load_pack(ANNY_RIG)
    assert torch.equal(pack.blendshapes, model.blendshapes.double())
    assert torch.equal(pack.template_joints, model.template_bone_heads.double())
    assert torch.equal(pack.skin_indices, model.vertex_bone_indices.long())
    assert pack.joint_names == list(model.bone_labels)
    assert tuple(pack.phenotype_labels) == PHENOTYPES


def test_damaged_pack_is_rebuilt(anny_body, tmp_path, monkeypatch):
    monkeypatch.setenv("GOALGRASP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(anny_pack, "_loaded", {})
    path = anny_pack.pack_path(ANNY_RIG)
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not a pack")
    pack = anny_pack.load_pack(ANNY_RIG)
    assert pack.blendshapes.shape[1] == anny_body.num_vertices
    monkeypatch.setattr(anny_pack, "_loaded", {})
    again = anny_pack.load_pack(ANNY_RIG)  # read back from the rebuilt file
    assert torch.equal(again.blendshapes, pack.blendshapes)


def test_generating_imports_neither_anny_nor_dynamo(anny_body):
    code = (
        "import sys\n"
        "import goalgrasp.cli, goalgrasp.pipeline\n"
        "from goalgrasp.model_cache import cached_models\n"
        "gnet, mnet, body = cached_models('anny')\n"
        "body.rest(body.default_shape())\n"
        "loaded = [m for m in ('anny', 'roma', 'torch._dynamo') if m in sys.modules]\n"
        "print(','.join(loaded))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "", f"imported at start-up: {out.stdout.strip()}"
