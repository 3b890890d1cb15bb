"""Body models: parameters, Anny, SMPL-X (with a fake model file), proxy meshes, export."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from contactlab.body import BodyOutput, BodyParams, ParamSpec
from contactlab.body.keypoints import BODY25, COCO17, SHOULDER_LIFT, lift_to_skin
from contactlab.body.proxy import (
    ProxyMesh,
    build_proxy,
    build_proxy_from_mesh,
    inside,
    load_proxy,
    proxy_cache_path,
    tree_layout,
    winding_number,
    winding_number_tree,
)
from contactlab.errors import ContactLabError

SPEC = ParamSpec("anny", num_pose_joints=4, num_shape=6)


def make_params(batch: int = 2, model: str = "anny", joints: int = 4, shape: int = 6, seed: int = 0) -> BodyParams:
    gen = torch.Generator().manual_seed(seed)
    return BodyParams(
        model=model,
        version="1.0",
        global_orient=torch.randn(batch, 3, generator=gen),
        transl=torch.randn(batch, 3, generator=gen),
        body_pose=torch.randn(batch, joints, 3, generator=gen),
        shape=torch.rand(batch, shape, generator=gen),
    )


def assert_params_equal(a: BodyParams, b: BodyParams) -> None:
    assert (a.model, a.version) == (b.model, b.version)
    for name, value in a.tensors().items():
        torch.testing.assert_close(value, getattr(b, name))


# -- parameters ---------------------------------------------------------
def test_params_dict_round_trip():
    params = make_params()
    assert_params_equal(BodyParams.from_dict(params.to_dict(), expect=SPEC), params)


def test_params_npz_round_trip(tmp_path):
    params = make_params()
    path = tmp_path / "p.npz"
    params.save_npz(path)
    assert_params_equal(BodyParams.load_npz(path, expect=SPEC), params)


def test_params_refuse_wrong_shape_naming_the_field():
    data = make_params().to_dict()
    data["body_pose"] = np.zeros((2, 5, 3)).tolist()
    with pytest.raises(ContactLabError) as err:
        BodyParams.from_dict(data, source="pair.json", expect=SPEC)
    assert err.value.field == "body_pose" and "pair.json" in str(err.value) and "(2, 5, 3)" in str(err.value)


def test_params_refuse_nan_naming_the_field():
    data = make_params().to_dict()
    data["transl"][1][2] = float("nan")
    with pytest.raises(ContactLabError) as err:
        BodyParams.from_dict(data, expect=SPEC)
    assert err.value.field == "transl" and "NaN" in str(err.value)


def test_params_refuse_wrong_model(tmp_path):
    path = tmp_path / "p.npz"
    make_params(model="smplx").save_npz(path)
    with pytest.raises(ContactLabError) as err:
        BodyParams.load_npz(path, expect=SPEC)
    assert err.value.field == "model" and "smplx" in str(err.value) and str(path) in str(err.value)


def test_params_refuse_missing_field():
    data = make_params().to_dict()
    del data["shape"]
    with pytest.raises(ContactLabError) as err:
        BodyParams.from_dict(data)
    assert err.value.field == "shape"


# -- Anny ---------------------------------------------------------------
def test_anny_forward_shapes(anny):
    out = anny.forward(anny.neutral_params(2))
    assert out.vertices.shape == (2, anny.num_vertices, 3)
    assert out.joints.shape == (2, len(anny.joint_names), 3)
    assert anny.faces.shape[1] == 3 and anny.faces.max() < anny.num_vertices
    assert len(anny.pose_joint_names) == anny.spec.num_pose_joints


def test_anny_frame_convention(anny):
    out = anny.forward(anny.neutral_params())
    kp = anny.keypoints(out, "coco17")[0]
    nose, l_wrist, r_wrist = kp[COCO17.index("nose")], kp[COCO17.index("left_wrist")], kp[COCO17.index("right_wrist")]
    ankles_y = kp[[COCO17.index("left_ankle"), COCO17.index("right_ankle")], 1].mean()
    ears_z = kp[[COCO17.index("left_ear"), COCO17.index("right_ear")], 2].mean()
    assert nose[1] - ankles_y > 1.0  # head above feet along +y
    assert nose[2] > ears_z + 0.05  # nose in front: +z
    assert l_wrist[0] > 0.1 and r_wrist[0] < -0.1  # left side towards +x


def test_anny_batch_of_different_phenotypes(anny):
    params = anny.neutral_params(2)
    params.shape[0, anny.shape_names.index("age")] = 0.0
    vertices = anny.forward(params).vertices
    heights = vertices[..., 1].amax(dim=1) - vertices[..., 1].amin(dim=1)
    assert heights[0] < heights[1] - 0.3  # the child is much shorter


def test_anny_gradients_reach_every_field(anny):
    params = anny.neutral_params(2)
    params = params.replace(**{k: (v + 0.05).requires_grad_(True) for k, v in params.tensors().items()})
    out = anny.forward(params)
    (out.vertices.square().sum() + anny.keypoints(out, "body25").sum()).backward()
    for name, value in params.tensors().items():
        assert value.grad is not None and value.grad.abs().sum() > 0, name


def test_anny_rest_model_kept_for_a_fixed_shape_only(anny):
    params = anny.neutral_params(2)
    first = anny.forward(params).vertices
    other = anny.forward(params.replace(shape=torch.full_like(params.shape, 0.8))).vertices
    assert not torch.allclose(first, other)  # a new shape: the kept rest model is not reused
    assert torch.equal(anny.forward(params).vertices, first)  # back to the first shape: the same vertices
    shape = params.shape.clone().requires_grad_(True)
    anny.forward(params.replace(shape=shape)).vertices.sum().backward()
    assert shape.grad is not None and shape.grad.abs().sum() > 0  # a shape being fitted keeps its gradient


def test_anny_global_orient_rotates_about_origin(anny):
    params = anny.neutral_params()
    rest = anny.forward(params).vertices[0]
    params.global_orient[0] = torch.tensor([0.0, math.pi / 2, 0.0])
    params.transl[0] = torch.tensor([1.0, 2.0, 3.0])
    turned = anny.forward(params).vertices[0]
    rot = torch.tensor([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    torch.testing.assert_close(turned, rest @ rot.T + torch.tensor([1.0, 2.0, 3.0]), atol=1e-4, rtol=0)


def test_anny_keypoints_layouts(anny):
    out = anny.forward(anny.neutral_params(2))
    coco, body25 = anny.keypoints(out, "coco17"), anny.keypoints(out, "body25")
    assert coco.shape == (2, 17, 3) and body25.shape == (2, 25, 3)
    shoulders = body25[:, [BODY25.index("left_shoulder"), BODY25.index("right_shoulder")]].mean(dim=1)
    torch.testing.assert_close(body25[:, BODY25.index("neck")], shoulders)
    torch.testing.assert_close(body25[:, BODY25.index("left_wrist")], coco[:, COCO17.index("left_wrist")])
    # the former signature (a vertex tensor) still works
    torch.testing.assert_close(anny.keypoints(out.vertices, "coco17"), coco)
    with pytest.raises(ContactLabError):
        anny.keypoints(out, "h36m")


def test_lift_to_skin_moves_the_point_towards_the_highest_vertices_above_it():
    rest = torch.tensor([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.01, 1.002, 0.0], [0.0, 0.5, 0.0], [0.5, 2.0, 0.0]],
                        dtype=torch.float64)
    weights = torch.tensor([[1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0]], dtype=torch.float64)
    lifted = lift_to_skin(weights, [0], rest, 0.5)
    # the skin above vertex 0: vertices 1 and 2 (within 5 mm of the top; vertex 4 is too far sideways)
    torch.testing.assert_close(lifted[0] @ rest, torch.tensor([0.0025, 0.5005, 0.0], dtype=torch.float64))
    torch.testing.assert_close(lifted[1], weights[1])
    assert float(lifted[0].sum()) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="row 1"):  # nothing above the highest vertex
        lift_to_skin(torch.eye(5, dtype=torch.float64)[[0, 4]], [1], rest, 0.5)


def test_anny_shoulders_lifted_towards_the_skin_follow_the_pose(anny, monkeypatch):
    import anny as anny_package

    from contactlab.body import keypoints as layouts

    assert SHOULDER_LIFT == 0.0  # the default keeps Anny's own regressor
    regressor = anny_package.KeypointsRegressor.coco(anny._model)
    plain = regressor.regression_weights.to(anny.dtype)
    assert anny._placed_like_detections(plain) is plain
    monkeypatch.setattr(layouts, "SHOULDER_LIFT", 0.8)
    lifted = anny._placed_like_detections(plain)
    rows = [regressor.labels.index("left_shoulder"), regressor.labels.index("right_shoulder")]
    others = [r for r in range(len(regressor.labels)) if r not in rows]
    torch.testing.assert_close(lifted[others], plain[others])
    rest = anny.forward(anny.neutral_params()).vertices[0]
    rise = (lifted[rows] @ rest - plain[rows] @ rest)[:, 1]
    assert bool(((rise > 0.02) & (rise < 0.05)).all())  # 0.8 of about 4 cm
    params = anny.neutral_params()
    params.body_pose[0, anny.pose_joint_names.index("clavicle.L"), 2] = 0.5  # move the left shoulder only
    moved = anny.forward(params).vertices[0]
    assert float((lifted[rows[0]] @ moved - lifted[rows[0]] @ rest).norm()) > 0.01
    torch.testing.assert_close(lifted[rows[1]] @ moved, lifted[rows[1]] @ rest)


def test_anny_forward_refuses_wrong_params(anny):
    params = anny.neutral_params().replace(shape=torch.zeros(1, 3))
    with pytest.raises(ContactLabError) as err:
        anny.forward(params)
    assert err.value.field == "shape"


# -- winding numbers and proxies ------------------------------------------
def sphere(subdivisions: int = 3) -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=subdivisions)


@pytest.mark.parametrize("ordered", [True, False])
def test_winding_number_of_a_sphere(ordered):
    mesh = sphere()
    vertices = torch.tensor(mesh.vertices, dtype=torch.float32)[None]
    faces = tree_layout(np.asarray(mesh.vertices), np.asarray(mesh.faces)) if ordered else mesh.faces
    faces = torch.tensor(faces)
    points = torch.tensor([[[0.0, 0.0, 0.0], [0.5, 0.3, -0.2], [1.5, 0.0, 0.0], [0.0, -3.0, 1.0]]])
    expected = torch.tensor([1.0, 1.0, 0.0, 0.0])
    for fn, tolerance in ((winding_number, 1e-4), (winding_number_tree, 5e-3)):
        w = fn(points, vertices, faces)[0]
        torch.testing.assert_close(w, expected, atol=tolerance, rtol=0)
        # reversed orientation flips the sign
        torch.testing.assert_close(fn(points, vertices, faces[:, [0, 2, 1]])[0], -w, atol=1e-4, rtol=0)


def test_tree_layout_pads_with_degenerate_faces_only():
    mesh = sphere(3)
    layout = tree_layout(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    assert len(layout) % 8 == 0 and len(layout) >= len(mesh.faces)
    real = layout[(layout[:, 0] != layout[:, 1]) | (layout[:, 1] != layout[:, 2])]
    assert sorted(map(tuple, real)) == sorted(map(tuple, np.asarray(mesh.faces)))


def test_winding_number_tree_matches_exact_in_chunks_with_gradients(monkeypatch):
    import contactlab.body.proxy as proxy_module

    mesh = sphere(2)
    faces = torch.tensor(tree_layout(np.asarray(mesh.vertices), np.asarray(mesh.faces)))
    vertices = torch.tensor(mesh.vertices, dtype=torch.float32)[None].requires_grad_(True)
    points = (torch.rand(1, 200, 3, generator=torch.Generator().manual_seed(1)) * 2.4 - 1.2).requires_grad_(True)
    exact = winding_number(points, vertices, faces)
    monkeypatch.setattr(proxy_module, "_CHUNK_ELEMENTS", 7 * len(faces))
    # Chunks sum the faces' solid angles in another order: float32 rounding of about 2e-5 (seen on AVX-512).
    torch.testing.assert_close(winding_number(points, vertices, faces), exact, atol=1e-4, rtol=0)
    tree = winding_number_tree(points, vertices, faces)
    monkeypatch.setattr(proxy_module, "_TREE_POINT_CHUNK", 37)
    torch.testing.assert_close(winding_number_tree(points, vertices, faces), tree)
    assert (tree - exact).abs().max() < 0.01
    expected = (points.norm(dim=-1) < 0.99).float()
    assert ((exact > 0.5).float() == expected).float().mean() > 0.95
    tree.sum().backward()
    assert torch.isfinite(points.grad).all() and points.grad.abs().sum() > 0
    assert torch.isfinite(vertices.grad).all() and vertices.grad.abs().sum() > 0


def test_winding_number_without_gradients_equals_the_differentiable_one(monkeypatch):
    """Without gradients the mesh's terms are computed once for all chunks of points (the metrics' inside
    test); the values are those of the differentiable path, which recomputes them per chunk."""
    import contactlab.body.proxy as proxy_module

    mesh = sphere(2)
    faces = torch.tensor(np.asarray(mesh.faces))
    vertices = torch.tensor(mesh.vertices, dtype=torch.float32)[None]
    points = torch.rand(1, 300, 3, generator=torch.Generator().manual_seed(2)) * 2.4 - 1.2
    monkeypatch.setattr(proxy_module, "_CHUNK_ELEMENTS", 11 * len(faces))  # 28 chunks
    with torch.no_grad():
        hoisted = winding_number(points, vertices, faces)
    differentiable = winding_number(points.clone().requires_grad_(True), vertices, faces)
    assert torch.equal(hoisted, differentiable.detach())
    assert ((hoisted > 0.5) == (points.norm(dim=-1) < 1.0)).float().mean() > 0.95


def test_inside_uses_threshold_and_box():
    mesh = sphere()
    vertices = torch.tensor(mesh.vertices, dtype=torch.float32)[None].repeat(2, 1, 1)
    vertices[1] += torch.tensor([5.0, 0.0, 0.0])
    points = torch.tensor([[0.0, 0.0, 0.0], [0.9, 0.0, 0.0], [5.0, 0.0, 0.0], [2.0, 2.0, 2.0]])[None].repeat(2, 1, 1)
    result = inside(points, vertices, torch.tensor(mesh.faces))
    assert result.tolist() == [[True, True, False, False], [False, False, True, False]]


def test_proxy_of_a_mesh_is_deterministic_and_refers_to_full_vertices():
    mesh = sphere(4)
    a = build_proxy_from_mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), 500)
    b = build_proxy_from_mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), 500)
    assert np.array_equal(a.vertex_index, b.vertex_index) and np.array_equal(a.faces, b.faces)
    assert 400 <= a.num_faces <= 500 and a.vertex_index.max() < len(mesh.vertices)
    assert np.array_equal(a.tree_faces, b.tree_faces) and a.tree_faces.max() < len(a.vertex_index)
    assert trimesh.Trimesh(mesh.vertices[a.vertex_index], a.faces, process=False).is_watertight


@pytest.fixture(scope="module")
def anny_proxy(anny) -> ProxyMesh:
    return build_proxy(anny)


def test_anny_proxy_face_count_and_follows_pose(anny, anny_proxy):
    assert 1000 <= anny_proxy.num_faces <= 3000
    params = anny.neutral_params(2)
    params.body_pose[:, anny.pose_joint_names.index("upperarm01.L")] = torch.tensor([0.0, 0.0, 1.0])
    params.transl[1] = torch.tensor([0.3, 0.0, 0.0])
    vertices = anny.forward(params).vertices
    posed = anny_proxy.posed(vertices)
    assert posed.shape == (2, len(anny_proxy.vertex_index), 3)
    torch.testing.assert_close(posed, vertices[:, torch.as_tensor(anny_proxy.vertex_index)])


def test_anny_proxy_inside_and_outside(anny, anny_proxy):
    vertices = torch.tensor(anny.neutral_vertices())[None]
    mesh = trimesh.Trimesh(vertices[0].numpy(), anny.faces, process=False)
    normals = torch.tensor(mesh.vertex_normals, dtype=torch.float32)[None]
    # vertices of the trunk, where the proxy is close to the full surface
    y = vertices[0, :, 1]
    trunk = ((y > y.min() + 0.45 * (y.max() - y.min())) & (y < y.min() + 0.7 * (y.max() - y.min()))
             & (vertices[0, :, 0].abs() < 0.12)).nonzero().squeeze(1)
    assert trunk.numel() > 200
    posed, faces = anny_proxy.posed(vertices), anny_proxy.faces_tensor()
    w_in = winding_number(vertices[:, trunk] - 0.03 * normals[:, trunk], posed, faces)
    w_out = winding_number(vertices[:, trunk] + 0.03 * normals[:, trunk], posed, faces)
    assert (w_in > 0.99).float().mean() > 0.95 and w_in.median() > 0.995
    assert (w_out.abs() < 0.01).float().mean() > 0.95
    far = vertices + torch.tensor([2.0, 0.0, 0.0])
    assert not anny_proxy.inside(far, vertices).any()


def test_load_proxy_caches_on_disk(anny, anny_proxy, tmp_path, monkeypatch):
    monkeypatch.setenv("CONTACTLAB_CACHE_DIR", str(tmp_path))
    import contactlab.body.proxy as proxy_module

    monkeypatch.setattr(proxy_module, "_MEMO", type(proxy_module._MEMO)())
    path = proxy_cache_path(anny, 2000)
    assert path.parent == tmp_path / "proxy" and not path.exists()
    loaded = load_proxy(anny)
    assert path.exists() and load_proxy(anny) is loaded
    assert np.array_equal(loaded.faces, anny_proxy.faces)
    monkeypatch.setattr(proxy_module, "_MEMO", type(proxy_module._MEMO)())
    monkeypatch.setattr(proxy_module, "build_proxy", lambda *a, **k: pytest.fail("rebuilt despite the cache"))
    again = load_proxy(anny)
    assert np.array_equal(again.vertex_index, anny_proxy.vertex_index)
    assert np.array_equal(again.tree_faces, anny_proxy.tree_faces)


# -- SMPL-X with a fake model file ------------------------------------------
def write_fake_smplx(folder, gender: str = "NEUTRAL"):
    """A random SMPL-X-shaped model: an ellipsoid with the arrays smplx.SMPLX reads."""
    rng = np.random.default_rng(0)
    blob = trimesh.creation.icosphere(subdivisions=5)  # 10242 vertices > SMPL-X's largest keypoint vertex id
    v_template = np.asarray(blob.vertices) * np.array([0.3, 0.9, 0.2])
    num_v, num_j = len(v_template), 55
    members = rng.integers(0, num_v, size=(num_j, 8))
    j_regressor = np.zeros((num_j, num_v))
    np.put_along_axis(j_regressor, members, 1.0 / 8, axis=1)
    joints = j_regressor @ v_template
    nearest = np.argmin(((v_template[:, None] - joints[None]) ** 2).sum(-1), axis=1)
    parents = np.array([0] + [(i - 1) // 2 for i in range(1, num_j)])
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"SMPLX_{gender}.npz"
    np.savez_compressed(
        path,
        v_template=v_template.astype(np.float32),
        f=np.asarray(blob.faces, dtype=np.uint32),
        shapedirs=(rng.normal(size=(num_v, 3, 20)) * 0.01).astype(np.float32),
        posedirs=np.zeros((num_v, 3, (num_j - 1) * 9), dtype=np.float32),
        J_regressor=j_regressor.astype(np.float32),
        weights=np.eye(num_j, dtype=np.float32)[nearest],
        kintree_table=np.stack([parents, np.arange(num_j)]).astype(np.int64),
        lmk_faces_idx=rng.integers(0, len(blob.faces), 51),
        lmk_bary_coords=np.full((51, 3), 1 / 3, dtype=np.float32),
        dynamic_lmk_faces_idx=rng.integers(0, len(blob.faces), (79, 17)),
        dynamic_lmk_bary_coords=np.full((79, 17, 3), 1 / 3, dtype=np.float32),
        hands_componentsl=np.eye(45, dtype=np.float32),
        hands_componentsr=np.eye(45, dtype=np.float32),
        hands_meanl=np.zeros(45, dtype=np.float32),
        hands_meanr=np.zeros(45, dtype=np.float32),
    )
    return path


@pytest.fixture(scope="module")
def fake_smplx_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("smplx_models")
    write_fake_smplx(folder / "smplx")  # the layout smplx.create accepts
    return folder


@pytest.fixture(scope="module")
def smplx_body(fake_smplx_dir):
    from contactlab.body.smplx import SmplxBody

    return SmplxBody(fake_smplx_dir)


def test_smplx_interface(smplx_body):
    from smplx.vertex_ids import vertex_ids

    body = smplx_body
    assert body.name == "smplx" and body.version == "0.1.28"
    assert len(body.pose_joint_names) == 21 and body.pose_joint_names[0] == "left_hip"
    assert body.pose_joint_names[-1] == "right_wrist" and len(body.shape_names) == 10
    params = body.neutral_params(2)
    params.shape[1, 0] = 2.0
    out = body.forward(params)
    assert out.vertices.shape == (2, 10242, 3) and out.joints.shape == (2, len(body.joint_names), 3)
    assert not torch.allclose(out.vertices[0], out.vertices[1])  # betas act
    assert body.neutral_vertices().shape == (10242, 3) and body.faces.dtype == np.int64
    coco = body.keypoints(out, "coco17")
    body25 = body.keypoints(out, "body25")
    assert coco.shape == (2, 17, 3) and body25.shape == (2, 25, 3)
    torch.testing.assert_close(coco[:, COCO17.index("nose")], out.vertices[:, vertex_ids["smplx"]["nose"]])
    torch.testing.assert_close(coco[:, COCO17.index("left_shoulder")], out.joints[:, 16])
    torch.testing.assert_close(body25[:, BODY25.index("right_heel")], out.vertices[:, vertex_ids["smplx"]["RHeel"]])
    torch.testing.assert_close(body25[:, BODY25.index("neck")], out.joints[:, [16, 17]].mean(dim=1))


def test_smplx_global_orient_about_origin_and_gradients(smplx_body):
    params = smplx_body.neutral_params()
    rest = smplx_body.forward(params).vertices[0]
    params.global_orient[0] = torch.tensor([0.0, math.pi / 2, 0.0])
    params.transl[0] = torch.tensor([1.0, 2.0, 3.0])
    turned = smplx_body.forward(params).vertices[0]
    rot = torch.tensor([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    torch.testing.assert_close(turned, rest @ rot.T + torch.tensor([1.0, 2.0, 3.0]), atol=1e-5, rtol=0)
    params = params.replace(**{k: (v + 0.1).requires_grad_(True) for k, v in params.tensors().items()})
    smplx_body.forward(params).vertices.square().sum().backward()
    for name, value in params.tensors().items():
        assert value.grad is not None and value.grad.abs().sum() > 0, name


def test_smplx_accepts_file_and_flat_folder(fake_smplx_dir):
    from contactlab.body.smplx import SmplxBody

    path = fake_smplx_dir / "smplx" / "SMPLX_NEUTRAL.npz"
    assert SmplxBody(path).model_file == path
    assert SmplxBody(path.parent).model_file == path


def test_smplx_missing_files_name_folder_and_expected_files(tmp_path):
    from contactlab.body.smplx import SmplxBody

    with pytest.raises(ContactLabError) as err:
        SmplxBody(tmp_path)
    message = str(err.value)
    assert str(tmp_path) in message and "SMPLX_NEUTRAL.npz" in message and "SMPLX_NEUTRAL.pkl" in message
    assert "smplx/" in message
    with pytest.raises(ContactLabError, match="model-path"):
        SmplxBody(None)


def test_smplx_broken_file_is_a_contactlab_error(tmp_path):
    from contactlab.body.smplx import SmplxBody

    path = tmp_path / "SMPLX_NEUTRAL.npz"
    np.savez(path, v_template=np.zeros((3, 3)))
    with pytest.raises(ContactLabError) as err:
        SmplxBody(tmp_path)
    assert str(path) in str(err.value)


# -- export -----------------------------------------------------------------
def test_body_export_keeps_face_order(anny, tmp_path, capsys):
    from contactlab.cli import main

    out = tmp_path / "anny.ply"
    assert main(["body", "export", str(out)]) == 0
    mesh = trimesh.load(out, process=False)
    assert np.array_equal(np.asarray(mesh.faces), anny.faces)
    np.testing.assert_allclose(mesh.vertices, anny.neutral_vertices(), atol=1e-5)
    assert capsys.readouterr().out.strip().startswith(f"wrote {out}")


def test_body_export_smplx(fake_smplx_dir, smplx_body, tmp_path):
    from contactlab.cli import main

    out = tmp_path / "smplx.ply"
    assert main(["body", "export", str(out), "--model", "smplx", "--model-path", str(fake_smplx_dir)]) == 0
    mesh = trimesh.load(out, process=False)
    assert np.array_equal(np.asarray(mesh.faces), smplx_body.faces)


def test_body_export_smplx_without_files_fails_cleanly(tmp_path, capsys):
    from contactlab.cli import main

    assert main(["body", "export", str(tmp_path / "x.ply"), "--model", "smplx", "--model-path", str(tmp_path)]) == 1
    assert "SMPLX_NEUTRAL.npz" in capsys.readouterr().err


def test_body_output_is_the_protocol_dataclass(anny):
    assert isinstance(anny.forward(anny.neutral_params()), BodyOutput)
