"""Generate Anny's 75-region table from its skinning weights and geometry.

Run ``python -m contactlab.annotate.build_regions`` (or ``contactlab regions
build``) to rewrite ``contactlab/resources/regions_anny.npz``; the result
depends only on Anny's data, so it is the same on every machine.

How the regions are made (on the neutral body, ContactLab's frame):

1. Mirror maps: a vertex's mirror comes from MakeHuman's ``hm08.mirror``
   through ``base_mesh_vertex_indices``; a face's mirror is the face with the
   mirrored vertex set (nearest mirrored centroid where none matches).
2. Only the left half is labelled (of each face and its mirror, the one with
   the larger centroid x); the right half is its mirror image, so symmetry is
   exact. The midline region 50 (front pelvis) is symmetric by construction.
3. Body parts from smoothed skinning weights: head, neck, torso, arm, hand,
   leg, foot.
4. Within each part, regions from geometry: front/back by the body's
   mid-depth (head, neck, torso) or by the limb's bending plane (arm, leg),
   bands along the limb axis or the height, split at equal-area quantiles
   so regions get similar areas; back of hand and palm by the hand plane.
5. Clean-up: disconnected pieces of a region go to the neighbour they share
   most edges with; the two finger regions are first joined across the
   knuckles by shortest paths over the hand, so each stays one patch.
6. Faces of the small inner meshes (eyes, mouth) take the region of the
   nearest face of the body surface.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sparse
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from contactlab.annotate import regions as rg
from contactlab.errors import ContactLabError

_AREA = {area: (left, right) for left, right, area in rg.SIDED_PAIRS}


def left_id(area: str) -> int:
    """Left region id of a body area (``"front skull"`` -> 66)."""
    return _AREA[area][0]


# Neck collar: y < a + b z under the jaw, y > a + b z above the shoulders, and
# within NECK_RADIUS (metres) of the neck's axis; fitted to Anny's neutral body.
NECK_TOP = (0.598, -0.33)
NECK_BOTTOM = (0.45, 0.3)
NECK_RADIUS = 0.095
SOLE_NORMAL_Y = 0.0
# Faces whose smoothed finger-bone weight exceeds this are fingers.
PHALANX_WEIGHT = 0.35
# The front pelvis: front torso below the hips, within this fraction of the hip joints' spread.
PELVIS_WIDTH = 0.7
# The hand begins this far (metres) before the wrist joint, along the forearm.
WRIST_MARGIN = 0.025

PARTS = ("head", "neck", "torso", "arm", "hand", "leg", "foot")


def bone_part(bone: str) -> str:
    """The body part a bone of Anny's rig skins."""
    stem = bone.split(".")[0]
    if stem in ("head", "eye"):
        return "head"
    if stem.startswith("neck"):
        return "neck"
    if stem in ("shoulder01", "upperarm01", "upperarm02", "lowerarm01", "lowerarm02"):
        return "arm"
    if stem == "wrist" or stem.startswith(("finger", "metacarpal")):
        return "hand"
    if stem.startswith(("upperleg", "lowerleg")):
        return "leg"
    if stem.startswith(("foot", "toe")):
        return "foot"
    return "torso"


def is_phalanx(bone: str) -> bool:
    """Finger bones past the knuckles (the thumb's first bone is its metacarpal)."""
    stem = bone.split(".")[0]
    return stem.startswith("finger") and stem != "finger1-1"


# -- the body's data ---------------------------------------------------------------


@dataclasses.dataclass
class BodyData:
    """What the generator reads of a body: neutral mesh, skinning, joints, mirror."""

    faces: np.ndarray  # (F, 3)
    vertices: np.ndarray  # (V, 3)
    weights: np.ndarray  # (V, B) dense skinning weights
    bone_labels: list[str]
    joints: dict[str, np.ndarray]
    vertex_mirror: np.ndarray  # (V,)


def read_hm08_mirror(path: Path) -> dict[int, int]:
    """MakeHuman's base-mesh mirror pairs (``left right side`` per line)."""
    pairs = {}
    for line_no, line in enumerate(path.read_text().splitlines(), 1):
        fields = line.split()
        if len(fields) < 2:
            continue
        try:
            pairs[int(fields[0])] = int(fields[1])
        except ValueError:
            raise ContactLabError("not a mirror pair", file=path, entry=line_no) from None
    return pairs


def anny_vertex_mirror(base_indices: np.ndarray, mirror_file: Path) -> np.ndarray:
    """Mirror of each Anny vertex through its MakeHuman base-mesh vertex."""
    pairs = read_hm08_mirror(mirror_file)
    vertex_of_base = {int(b): v for v, b in enumerate(base_indices)}
    mirror = np.array([vertex_of_base.get(pairs.get(int(b), -1), -1) for b in base_indices])
    if (mirror < 0).any() or not np.array_equal(mirror[mirror], np.arange(len(mirror))):
        raise ContactLabError("the base-mesh mirror does not map Anny's vertices onto themselves", file=mirror_file)
    return mirror


def load_anny_data() -> BodyData:
    import torch

    from contactlab.body import load_body_model

    model = load_body_model("anny")
    with torch.no_grad():
        output = model.forward(model.neutral_params())
    vertices = output.vertices[0].double().numpy()
    joints = output.joints[0].double().numpy()
    indices, values = model.skinning_weights
    weights = np.zeros((model.num_vertices, len(model.bone_labels)))
    np.add.at(weights, (np.arange(model.num_vertices)[:, None].repeat(indices.shape[1], 1), indices), values)
    mirror = anny_vertex_mirror(model.base_mesh_vertex_indices, model.data_dir / "mpfb2/mesh_metadata/hm08.mirror")
    return BodyData(
        faces=np.asarray(model.faces, dtype=np.int64),
        vertices=vertices,
        weights=weights,
        bone_labels=list(model.bone_labels),
        joints=dict(zip(model.bone_labels, joints)),
        vertex_mirror=mirror,
    )


# -- mesh helpers --------------------------------------------------------------------


@dataclasses.dataclass
class MeshGeometry:
    """Per-face geometry and adjacency of a triangle mesh."""

    faces: np.ndarray
    vertices: np.ndarray
    centroids: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    edges: np.ndarray  # (E, 2) pairs of faces sharing an edge
    main: np.ndarray  # (F,) bool: face of the largest connected piece (the body surface)
    bridge: np.ndarray  # (F,) nearest main face of each face (itself for main faces)

    @classmethod
    def of(cls, faces: np.ndarray, vertices: np.ndarray) -> "MeshGeometry":
        faces = np.asarray(faces, dtype=np.int64)
        corners = np.asarray(vertices, dtype=np.float64)[faces]
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        doubled = np.linalg.norm(cross, axis=1)
        normals = cross / np.maximum(doubled, 1e-20)[:, None]
        edges = rg.face_adjacency(faces)
        _, piece = connected_components(_graph(edges, len(faces)), directed=False)
        areas = doubled / 2
        piece_area = np.bincount(piece, weights=areas)
        main = piece == np.argmax(piece_area)
        centroids = corners.mean(axis=1)
        bridge = np.arange(len(faces))
        main_ids = np.flatnonzero(main)
        if (~main).any():
            _, nearest = cKDTree(centroids[main]).query(centroids[~main])
            bridge[~main] = main_ids[nearest]
        return cls(faces, np.asarray(vertices, dtype=np.float64), centroids, normals, areas, edges, main, bridge)


def _graph(edges: np.ndarray, size: int) -> sparse.csr_matrix:
    data = np.ones(len(edges))
    return sparse.coo_matrix((data, (edges[:, 0], edges[:, 1])), shape=(size, size)).tocsr()


def region_pieces(geometry: MeshGeometry, face_region: np.ndarray) -> np.ndarray:
    """Connected piece id of each face within its region.

    Faces connect through shared edges; a face of a small inner mesh (eyes,
    mouth) also connects to its nearest face of the body surface.
    """
    edges = np.concatenate([geometry.edges, np.stack([np.arange(len(face_region)), geometry.bridge], axis=1)])
    edges = edges[face_region[edges[:, 0]] == face_region[edges[:, 1]]]
    _, piece = connected_components(_graph(edges, len(face_region)), directed=False)
    return piece


def pieces_per_region(geometry: MeshGeometry, face_region: np.ndarray) -> np.ndarray:
    """(75,) number of connected pieces of each region (1 everywhere is right)."""
    piece = region_pieces(geometry, face_region)
    counts = np.zeros(rg.NUM_REGIONS, dtype=np.int64)
    for region in range(rg.NUM_REGIONS):
        counts[region] = len(np.unique(piece[face_region == region]))
    return counts


def region_areas(geometry: MeshGeometry, face_region: np.ndarray) -> np.ndarray:
    return np.bincount(face_region, weights=geometry.areas, minlength=rg.NUM_REGIONS)


def split_by_area(values: np.ndarray, areas: np.ndarray, fractions: list[float]) -> np.ndarray:
    """Band index of each value, cutting the sorted values at cumulative area fractions."""
    order = np.argsort(values, kind="stable")
    cumulative = np.cumsum(areas[order]) / areas.sum()
    bounds = np.cumsum(fractions)[:-1] / np.sum(fractions)
    band = np.empty(len(values), dtype=np.int64)
    band[order] = np.searchsorted(bounds, cumulative - 0.5 * areas[order] / areas.sum())
    return band


def above_area_median(
    values: np.ndarray, areas: np.ndarray, mask: np.ndarray | None = None, extra_above: float = 0.0
) -> np.ndarray:
    """True where ``values`` exceed their area-weighted median (over ``mask``).

    ``extra_above`` is area the upper side gets anyway (it moves the cut up).
    """
    mask = np.ones(len(values), dtype=bool) if mask is None else mask
    if not mask.any():
        return np.zeros(len(values), dtype=bool)
    order = np.argsort(values[mask], kind="stable")
    cumulative = np.cumsum(areas[mask][order])
    half = min((cumulative[-1] + extra_above) / 2, cumulative[-1])
    median = values[mask][order][min(np.searchsorted(cumulative, half), len(order) - 1)]
    return values > median


def balanced_back_piece(geometry: MeshGeometry, ids: np.ndarray, depth: np.ndarray, extra_front: float) -> np.ndarray:
    """Faces ``ids`` behind a plane ``depth < cut``, keeping only the piece holding the back-most face.

    The cut is chosen (by bisection) so the back piece has half the area,
    counting ``extra_front`` on the front side. Pieces cut off behind the
    plane (the inside of the mouth) stay in front.
    """
    areas = geometry.areas[ids]
    target = (areas.sum() + extra_front) / 2
    local = np.full(len(geometry.faces), -1)
    local[ids] = np.arange(len(ids))
    edges = geometry.edges[(local[geometry.edges[:, 0]] >= 0) & (local[geometry.edges[:, 1]] >= 0)]
    edges = local[edges]
    anchor = int(np.argmin(depth))
    low, high = float(depth.min()), float(depth.max())
    back = np.zeros(len(ids), dtype=bool)
    for _ in range(40):
        cut = (low + high) / 2
        behind = depth < cut
        kept = edges[behind[edges[:, 0]] & behind[edges[:, 1]]]
        _, piece = connected_components(_graph(kept, len(ids)), directed=False)
        back = behind & (piece == piece[anchor])
        if areas[back].sum() < target:
            low = cut
        else:
            high = cut
    return back


def project_on_polyline(points: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arc length, closest axis point and segment index of each point on a polyline."""
    best = np.full(len(points), np.inf)
    arc = np.zeros(len(points))
    foot = np.zeros_like(points)
    segment = np.zeros(len(points), dtype=np.int64)
    start = 0.0
    for i in range(len(nodes) - 1):
        a, b = nodes[i], nodes[i + 1]
        length = np.linalg.norm(b - a)
        t = (points - a) @ (b - a) / length**2
        if i > 0:
            t = np.maximum(t, 0.0)
        if i < len(nodes) - 2:
            t = np.minimum(t, 1.0)
        closest = a + t[:, None] * (b - a)
        dist = np.linalg.norm(points - closest, axis=1)
        better = dist < best
        best[better], arc[better], foot[better], segment[better] = dist[better], start + t[better] * length, \
            closest[better], i
        start += length
    return arc, foot, segment


def perpendicular(direction: np.ndarray, axis: np.ndarray) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    out = direction - (direction @ axis) * axis
    return out / np.linalg.norm(out)


# -- labelling the left half ------------------------------------------------------


class LeftHalfLabeller:
    """Assigns a left (or midline) region to each face of the body's left half."""

    def __init__(self, data: BodyData, geometry: MeshGeometry, left: np.ndarray) -> None:
        self.data, self.geo, self.left = data, geometry, left
        self.labels = np.full(len(data.faces), -1, dtype=np.int64)
        self.part, self.phalanx = self._parts()
        self._extend_hand()
        self.z_mid = self._mid_depth()

    # -- parts from skinning ---------------------------------------------------
    def _smoothed_vertex_field(self, field: np.ndarray, iterations: int = 4) -> np.ndarray:
        faces, size = self.data.faces, len(self.data.vertices)
        pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        adjacency = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(size, size))
        adjacency = (adjacency + adjacency.T).tocsr()
        adjacency.data[:] = 1.0
        mean = sparse.diags(1.0 / np.asarray(adjacency.sum(axis=1)).ravel()) @ adjacency
        for _ in range(iterations):
            field = 0.5 * field + 0.5 * (mean @ field)
        return field

    def _parts(self) -> tuple[np.ndarray, np.ndarray]:
        bones = self.data.bone_labels
        membership = np.array([[bone_part(b) == p for p in PARTS] for b in bones], dtype=np.float64)
        part_weight = self._smoothed_vertex_field(self.data.weights @ membership)
        part = part_weight[self.data.faces].mean(axis=1).argmax(axis=1)
        phalanx_weight = self._smoothed_vertex_field(self.data.weights @ np.array([is_phalanx(b) for b in bones], float))
        phalanx = phalanx_weight[self.data.faces].mean(axis=1) > PHALANX_WEIGHT
        return part, phalanx

    def _extend_hand(self) -> None:
        """The hand starts WRIST_MARGIN before the wrist joint (more area for the small hand regions)."""
        arm = self.faces_of("arm")
        elbow, wrist = self.joint("lowerarm01.L"), self.joint("wrist.L")
        axis = (wrist - elbow) / np.linalg.norm(wrist - elbow)
        past = (self.geo.centroids[arm] - wrist) @ axis > -WRIST_MARGIN
        self.part[arm[past]] = PARTS.index("hand")

    def _mid_depth(self):
        """z half-way between the front and the back midline at each height."""
        vertices = self.data.vertices
        midline = np.flatnonzero(self.data.vertex_mirror == np.arange(len(vertices)))
        main_vertices = np.unique(self.data.faces[self.geo.main])
        midline = np.intersect1d(midline, main_vertices)
        y, z = vertices[midline, 1], vertices[midline, 2]
        bins = np.linspace(y.min(), y.max(), 60)
        centres, mids = [], []
        for lo, hi in zip(bins[:-1], bins[1:]):
            inside = (y >= lo) & (y <= hi)
            if inside.sum() >= 2:
                centres.append((lo + hi) / 2)
                mids.append((z[inside].max() + z[inside].min()) / 2)
        centres, mids = np.array(centres), np.array(mids)
        return lambda heights: np.interp(heights, centres, mids)

    def faces_of(self, part: str) -> np.ndarray:
        return np.flatnonzero(self.left & self.geo.main & (self.part == PARTS.index(part)))

    def joint(self, name: str) -> np.ndarray:
        return self.data.joints[name]

    # -- region rules ------------------------------------------------------------
    def label(self) -> np.ndarray:
        self._label_head_neck()
        self._label_torso()
        self._label_arm()
        self._label_hand()
        self._label_leg()
        self._label_foot()
        return self.labels

    def _front(self, ids: np.ndarray) -> np.ndarray:
        c = self.geo.centroids[ids]
        return c[:, 2] > self.z_mid(c[:, 1])

    def _label_head_neck(self) -> None:
        """Neck: a collar between the shoulders' line and the jaw, near the neck's axis."""
        ids = np.concatenate([self.faces_of("head"), self.faces_of("neck"), self.faces_of("torso")])
        c = self.geo.centroids[ids]
        depth = c[:, 2] - self.z_mid(c[:, 1])
        top = NECK_TOP[0] + NECK_TOP[1] * c[:, 2]
        bottom = NECK_BOTTOM[0] + NECK_BOTTOM[1] * c[:, 2]
        radius = np.hypot(c[:, 0], depth)
        neck = (c[:, 1] < top) & (c[:, 1] > bottom) & (radius < NECK_RADIUS)
        head = c[:, 1] >= top
        # The neck splits at its mid-depth, the skull at a vertical (coronal) plane.
        is_front = above_area_median(depth[neck], self.geo.areas[ids[neck]])
        self.labels[ids[neck]] = np.where(is_front, left_id("front neck"), left_id("back neck"))
        # The eyes and the inside of the mouth (inner meshes) join the front skull.
        inner_area = self.geo.areas[self.left & ~self.geo.main].sum()
        back = balanced_back_piece(self.geo, ids[head], c[head, 2], inner_area)
        self.labels[ids[head]] = np.where(back, left_id("back skull"), left_id("front skull"))
        self.torso_faces = ids[~neck & ~head]

    def _label_torso(self) -> None:
        ids = self.torso_faces
        c = self.geo.centroids[ids]
        areas = self.geo.areas[ids]
        front = self._front(ids)
        hip = self.joint("upperleg01.L")
        pelvis = front & (c[:, 1] < hip[1] - 0.02) & (c[:, 0] < PELVIS_WIDTH * hip[0])
        front_ids = front & ~pelvis
        band = split_by_area(c[front_ids, 1], areas[front_ids], [1, 1, 1, 1])
        names = ["lower belly", "upper belly", "lower chest", "upper chest"]
        self.labels[ids[front_ids]] = [left_id(names[b]) for b in band]
        self.labels[ids[pelvis]] = rg.MIDLINE_REGION
        back = ~front
        band = split_by_area(c[back, 1], areas[back], [1, 1, 1, 2])
        names = ["butt", "lower back", "middle back", "upper back"]
        upper = band == 3
        inner = split_by_area(c[back, 0][upper], areas[back][upper], [1, 1]) == 0
        region = np.array([left_id(names[b]) if b < 3 else 0 for b in band])
        region[np.flatnonzero(upper)] = np.where(inner, left_id("inner upper back"), left_id("outer upper back"))
        self.labels[ids[back]] = region

    def _limb_front(self, ids: np.ndarray, nodes: np.ndarray, fronts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Arc length along the limb axis, and how far in front of the axis each face is."""
        c = self.geo.centroids[ids]
        arc, foot, segment = project_on_polyline(c, nodes)
        front_dir = np.stack(fronts)[segment]
        return arc, np.einsum("ij,ij->i", c - foot, front_dir)

    def _label_arm(self) -> None:
        ids = self.faces_of("arm")
        shoulder, elbow, wrist = (self.joint(n) for n in ("upperarm01.L", "lowerarm01.L", "wrist.L"))
        top = self.joint("shoulder01.L")
        upper, fore = elbow - shoulder, wrist - elbow
        nodes = np.stack([top, shoulder, elbow, wrist])
        fronts = [perpendicular(fore, upper), perpendicular(fore, upper), perpendicular(-upper, fore)]
        elbow_arc = np.linalg.norm(shoulder - top) + np.linalg.norm(upper)
        self._label_limb(
            ids, nodes, fronts, elbow_arc, 2 / 8,
            [("front shoulder", "back shoulder"), ("front upper arm", "back upper arm")],
            ("front elbow", "back elbow"),
            [("front forearm", "back forearm")],
        )

    def _label_leg(self) -> None:
        ids = self.faces_of("leg")
        hip, knee, ankle = (self.joint(n) for n in ("upperleg01.L", "lowerleg01.L", "foot.L"))
        nodes = np.stack([hip, knee, ankle])
        forward = np.array([0.0, 0.0, 1.0])
        fronts = [perpendicular(forward, knee - hip), perpendicular(forward, ankle - knee)]
        self._label_limb(
            ids, nodes, fronts, np.linalg.norm(knee - hip), 2 / 10,
            [("front upper thigh", "back upper thigh"), ("front lower thigh", "back lower thigh")],
            ("front knee", "back knee"),
            [("front shin", "back shin (calf)"), ("front lower leg", "back lower leg")],
        )

    def _label_limb(self, ids, nodes, fronts, joint_arc, joint_share, above, joint_names, below) -> None:
        """Bands along a limb above a joint, a band centred on the joint, bands below.

        ``joint_share`` is the fraction of the limb's area given to the joint
        band; the rest is cut at equal areas.
        """
        arc, frontness = self._limb_front(ids, nodes, fronts)
        areas = self.geo.areas[ids]
        distance = np.abs(arc - joint_arc)
        order = np.argsort(distance, kind="stable")
        cumulative = np.cumsum(areas[order]) / areas.sum()
        width = distance[order][min(np.searchsorted(cumulative, joint_share), len(order) - 1)]
        at_joint = distance <= width
        is_front = above_area_median(frontness, areas, at_joint)
        region = np.where(is_front, left_id(joint_names[0]), left_id(joint_names[1]))
        for mask, bands in ((~at_joint & (arc < joint_arc), above), (~at_joint & (arc > joint_arc), below)):
            band = split_by_area(arc[mask], areas[mask], [1] * len(bands))
            front_ids = np.array([left_id(b[0]) for b in bands])[band]
            back_ids = np.array([left_id(b[1]) for b in bands])[band]
            for b in range(len(bands)):
                in_band = np.flatnonzero(mask)[band == b]
                is_front[in_band] = above_area_median(frontness[in_band], areas[in_band])
            region[mask] = np.where(is_front[mask], front_ids, back_ids)
        self.labels[ids] = region

    def _label_hand(self) -> None:
        ids = self.faces_of("hand")
        wrist, index, little = (self.joint(n) for n in ("wrist.L", "finger2-1.L", "finger5-1.L"))
        back_direction = np.cross(index - wrist, little - wrist)
        back_direction /= np.linalg.norm(back_direction)
        dorsal = self.geo.normals[ids] @ back_direction > 0
        fingers = self.phalanx[ids]
        self.labels[ids] = np.where(
            fingers,
            np.where(dorsal, left_id("back of fingers"), left_id("palm side of fingers")),
            np.where(dorsal, left_id("back of hand"), left_id("palm")),
        )
        self.hand_faces = ids

    def _label_foot(self) -> None:
        ids = self.faces_of("foot")
        sole = self.geo.normals[ids, 1] < SOLE_NORMAL_Y
        self.labels[ids] = np.where(sole, left_id("sole"), left_id("top of foot"))


# -- clean-up ----------------------------------------------------------------------


def smooth_borders(geometry: MeshGeometry, labels: np.ndarray, scope: np.ndarray, iterations: int = 3) -> None:
    """A face whose edge neighbours (in ``scope``) share one other region takes it; evens saw-tooth borders."""
    a, b = geometry.edges[:, 0], geometry.edges[:, 1]
    inside = scope[a] & scope[b]
    a, b = a[inside], b[inside]
    for _ in range(iterations):
        votes = sparse.coo_matrix(
            (np.ones(2 * len(a)), (np.concatenate([a, b]), labels[np.concatenate([b, a])])),
            shape=(len(labels), rg.NUM_REGIONS),
        ).toarray()
        best = votes.argmax(axis=1)
        switch = scope & (votes.max(axis=1) >= 2) & (best != labels) & (labels != rg.MIDLINE_REGION)
        if not switch.any():
            return
        labels[switch] = best[switch]


def join_pieces(geometry: MeshGeometry, labels: np.ndarray, region: int, allowed: np.ndarray) -> None:
    """Connect the pieces of ``region`` by shortest paths through ``allowed`` faces."""
    allowed_ids = np.flatnonzero(allowed)
    local = np.full(len(labels), -1)
    local[allowed_ids] = np.arange(len(allowed_ids))
    edges = geometry.edges[allowed[geometry.edges[:, 0]] & allowed[geometry.edges[:, 1]]]
    lengths = np.linalg.norm(geometry.centroids[edges[:, 0]] - geometry.centroids[edges[:, 1]], axis=1)
    graph = sparse.coo_matrix((lengths, (local[edges[:, 0]], local[edges[:, 1]])),
                              shape=(len(allowed_ids),) * 2).tocsr()
    graph = graph.maximum(graph.T)
    for _ in range(20):
        piece = region_pieces(geometry, labels)
        members = np.flatnonzero(labels == region)
        pieces = np.unique(piece[members])
        if len(pieces) <= 1:
            return
        sizes = [geometry.areas[members[piece[members] == p]].sum() for p in pieces]
        biggest = pieces[int(np.argmax(sizes))]
        sources = local[members[piece[members] == biggest]]
        targets = local[members[piece[members] != biggest]]
        distance, predecessor, _ = dijkstra(graph, indices=sources[sources >= 0], min_only=True,
                                         return_predecessors=True)
        targets = targets[targets >= 0]
        node = targets[np.argmin(distance[targets])]
        while node >= 0:
            labels[allowed_ids[node]] = region
            node = predecessor[node]


def absorb_islands(geometry: MeshGeometry, labels: np.ndarray, scope: np.ndarray) -> None:
    """Give every extra piece of a region to the neighbour sharing most edges with it."""
    for _ in range(50):
        piece = region_pieces(geometry, labels)
        ids = np.flatnonzero(scope)
        piece_area = np.bincount(piece[ids], weights=geometry.areas[ids], minlength=len(labels))
        keep = {}
        for face in ids:
            region, p = labels[face], piece[face]
            if region not in keep or piece_area[p] > piece_area[keep[region]]:
                keep[region] = p
        kept = set(keep.values())
        islands = [p for p in np.unique(piece[ids]) if p not in kept]
        if not islands:
            return
        a, b = geometry.edges[:, 0], geometry.edges[:, 1]
        for p in islands:
            inside = piece == p
            border = np.concatenate([labels[b[inside[a] & ~inside[b] & scope[b]]],
                                     labels[a[inside[b] & ~inside[a] & scope[a]]]])
            if len(border):
                labels[inside] = np.bincount(border).argmax()
    raise ContactLabError("region clean-up did not converge")


# -- the whole scheme ------------------------------------------------------------------


def left_half(geometry: MeshGeometry, face_mirror: np.ndarray) -> np.ndarray:
    """Of each face and its mirror, the one further towards +x (ties: lower index)."""
    x = geometry.centroids[:, 0]
    index = np.arange(len(x))
    return (x > x[face_mirror]) | ((x == x[face_mirror]) & (index <= face_mirror))


def build_scheme(data: BodyData, model: str = "anny") -> rg.RegionScheme:
    geometry = MeshGeometry.of(data.faces, data.vertices)
    face_mirror = rg.face_mirror_from_vertex_mirror(data.faces, data.vertex_mirror, data.vertices)
    if (face_mirror == np.arange(len(face_mirror))).any():
        raise ContactLabError("some faces are their own mirror; the generator expects none")
    left = left_half(geometry, face_mirror)
    labeller = LeftHalfLabeller(data, geometry, left)
    labels = labeller.label()
    scope = left & geometry.main
    smooth_borders(geometry, labels, scope)
    hand = np.zeros(len(labels), dtype=bool)
    hand[labeller.hand_faces] = True
    for area in ("back of fingers", "palm side of fingers"):
        join_pieces(geometry, labels, left_id(area), hand)
    absorb_islands(geometry, labels, scope)
    inner_left = left & ~geometry.main
    labels[inner_left] = labels[geometry.bridge[inner_left]]
    _mirror_to_right(labels, left, face_mirror, geometry, inner_left)
    vertex_region = _vertex_regions(data, labels, left)
    return rg.RegionScheme(model, labels, vertex_region, face_mirror, data.vertex_mirror)


def _mirror_to_right(labels, left, face_mirror, geometry, inner_left) -> None:
    right = ~left
    labels[right] = rg.REGION_MIRROR[labels[face_mirror[right]]]
    # Inner-mesh faces bridged to a right face were labelled before the right side existed.
    stale = inner_left & (labels < 0)
    if stale.any():
        labels[stale] = labels[geometry.bridge[stale]]
        labels[face_mirror[stale]] = rg.REGION_MIRROR[labels[stale]]
    if (labels < 0).any():
        raise ContactLabError(f"{int((labels < 0).sum())} faces were left without a region")


def _vertex_regions(data: BodyData, labels: np.ndarray, left: np.ndarray) -> np.ndarray:
    """Vertex regions from the left faces, mirrored; midline vertices follow the left side."""
    vertex_region = rg.vertex_regions_from_faces(data.faces, labels, len(data.vertices), face_mask=left)
    mirror = data.vertex_mirror
    x = data.vertices[:, 0]
    right = (x < x[mirror]) & (mirror != np.arange(len(mirror)))
    vertex_region[right] = rg.REGION_MIRROR[vertex_region[mirror[right]]]
    return vertex_region


def generate(model: str = "anny") -> rg.RegionScheme:
    if model != "anny":
        raise ContactLabError(f"the region generator knows only Anny, not {model!r}")
    return build_scheme(load_anny_data(), model)


def write_table(scheme: rg.RegionScheme, path: Path | None = None) -> Path:
    path = rg.table_path(scheme.model) if path is None else Path(path)
    rg.save_table(path, rg.scheme_arrays(scheme))
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m contactlab.annotate.build_regions", description=__doc__.split("\n")[0])
    parser.add_argument("--out", help="output table (default: the committed resources table)")
    args = parser.parse_args(argv)
    start = time.monotonic()
    scheme = generate("anny")
    path = write_table(scheme, args.out)
    print(f"wrote {path} ({scheme.num_faces} faces, {time.monotonic() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
