"""The 75 contact regions of a body (FlickrCI3D-style signatures).

A :class:`RegionScheme` says which of the 75 regions each face and vertex of
one body topology belongs to, how regions, faces and vertices mirror left to
right, and how the 75 regions merge into coarser levels of 37, 17 and 9.

Region ids mean the same body area on every topology, so names, the region
mirror and the levels are constants of this module; only the face and vertex
maps differ per topology. ``load_region_scheme("anny")`` reads the committed
table ``contactlab/resources/regions_anny.npz`` (made by
``contactlab.annotate.build_regions``); SMPL-X users load the dataset's
official map with :meth:`RegionScheme.from_contact_regions_json` or
:meth:`RegionScheme.from_vertex_map` (JSON or npz: pickles are never read).

Reading of the region ids (``docs/regions-ci3d75.csv`` of the shared notes,
ambiguous readings resolved as documented in ``docs/regions.md``):

* 37 left regions, 37 right ones and one midline region, 50 "front pelvis",
  which is its own mirror.
* 7 / 58 (both read "right upper chest"): 7 is the right upper chest
  (mirror of 59), 58 the right lower chest (mirror of 61).
* 11 / 34 (both read "back left elbow"): 11 is the back of the left elbow
  (mirror of 24), 34 the front (mirror of 44).
* 19 / 46 (both read "front right upper thigh"): 19 is the upper part
  (mirror of 45), 46 the lower part (mirror of 20).
* 41 / 70 and 38 / 63 (each pair read "upper back"): 41 and 38 are the inner
  upper back (beside the spine), 70 and 63 the outer upper back (over the
  shoulder blade); 41 mirrors 38, 70 mirrors 63.
* 1 / 67 and 42 / 65 (read "foot"): 1 and 42 are the top of the foot (with
  the toes and heel), 67 and 65 the sole.
* 3 / 33 and 26 / 40 (read "fingers"): 3 and 26 are the back (dorsal side)
  of the fingers, 33 and 40 their palm side.
* "hand" (17, 27) is the back of the hand, "palm" (72, 23) the palm.
* Lower leg: "shin" is the upper half of the lower leg, "lower leg" the half
  above the ankle; front shin 25 / 22, front lower leg 60 / 62, back shin
  (calf) 56 / 36, back lower leg 21 / 18.
"""

from __future__ import annotations

import colorsys
import dataclasses
import functools
import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from contactlab import paths
from contactlab.errors import ContactLabError

NUM_REGIONS = 75
MIDLINE_REGION = 50
LEVEL_KEYS = ("75", "37", "17", "9")
TABLE_FORMAT = 1

# (left id, right id, body area) for the 37 sided pairs, head to toe.
SIDED_PAIRS: tuple[tuple[int, int, str], ...] = (
    (66, 51, "front skull"),
    (39, 52, "back skull"),
    (54, 47, "front neck"),
    (14, 43, "back neck"),
    (73, 31, "front shoulder"),
    (2, 29, "back shoulder"),
    (59, 7, "upper chest"),
    (61, 58, "lower chest"),
    (0, 4, "upper belly"),
    (74, 68, "lower belly"),
    (41, 38, "inner upper back"),
    (70, 63, "outer upper back"),
    (35, 13, "middle back"),
    (48, 10, "lower back"),
    (71, 9, "butt"),
    (49, 37, "front upper arm"),
    (57, 6, "back upper arm"),
    (34, 44, "front elbow"),
    (11, 24, "back elbow"),
    (5, 32, "front forearm"),
    (69, 8, "back forearm"),
    (17, 27, "back of hand"),
    (72, 23, "palm"),
    (3, 26, "back of fingers"),
    (33, 40, "palm side of fingers"),
    (45, 19, "front upper thigh"),
    (20, 46, "front lower thigh"),
    (15, 55, "back upper thigh"),
    (53, 28, "back lower thigh"),
    (64, 16, "front knee"),
    (30, 12, "back knee"),
    (25, 22, "front shin"),
    (60, 62, "front lower leg"),
    (56, 36, "back shin (calf)"),
    (21, 18, "back lower leg"),
    (1, 42, "top of foot"),
    (67, 65, "sole"),
)
MIDLINE_NAMES = {MIDLINE_REGION: "front pelvis"}

# Coarse levels: (name, body areas of SIDED_PAIRS, sided?, midline ids).
# A sided group gives a left and a right coarse region; an unsided one a
# single coarse region holding both sides (and the listed midline regions).
_LEVEL_GROUPS: dict[str, tuple[tuple[str, tuple[str, ...], bool, tuple[int, ...]], ...]] = {
    "37": (
        ("front pelvis", (), False, (MIDLINE_REGION,)),
        ("head", ("front skull", "back skull"), True, ()),
        ("neck", ("front neck", "back neck"), True, ()),
        ("shoulder", ("front shoulder", "back shoulder"), True, ()),
        ("chest", ("upper chest", "lower chest"), True, ()),
        ("belly", ("upper belly", "lower belly"), True, ()),
        ("upper back", ("inner upper back", "outer upper back"), True, ()),
        ("middle and lower back", ("middle back", "lower back"), True, ()),
        ("butt", ("butt",), True, ()),
        ("upper arm", ("front upper arm", "back upper arm"), True, ()),
        ("elbow", ("front elbow", "back elbow"), True, ()),
        ("forearm", ("front forearm", "back forearm"), True, ()),
        ("hand", ("back of hand", "palm", "back of fingers", "palm side of fingers"), True, ()),
        ("front thigh", ("front upper thigh", "front lower thigh"), True, ()),
        ("back thigh", ("back upper thigh", "back lower thigh"), True, ()),
        ("knee", ("front knee", "back knee"), True, ()),
        ("front lower leg", ("front shin", "front lower leg"), True, ()),
        ("back lower leg", ("back shin (calf)", "back lower leg"), True, ()),
        ("foot", ("top of foot", "sole"), True, ()),
    ),
    "17": (
        ("head", ("front skull", "back skull"), False, ()),
        ("neck", ("front neck", "back neck"), False, ()),
        ("chest", ("upper chest", "lower chest"), False, ()),
        ("abdomen", ("upper belly", "lower belly"), False, (MIDLINE_REGION,)),
        ("upper back", ("inner upper back", "outer upper back"), False, ()),
        ("lower back", ("middle back", "lower back"), False, ()),
        ("butt", ("butt",), False, ()),
        ("upper arm", ("front shoulder", "back shoulder", "front upper arm", "back upper arm",
                       "front elbow", "back elbow"), True, ()),
        ("forearm", ("front forearm", "back forearm"), True, ()),
        ("hand", ("back of hand", "palm", "back of fingers", "palm side of fingers"), True, ()),
        ("thigh", ("front upper thigh", "front lower thigh", "back upper thigh", "back lower thigh",
                   "front knee", "back knee"), True, ()),
        ("lower leg and foot", ("front shin", "front lower leg", "back shin (calf)", "back lower leg",
                                "top of foot", "sole"), True, ()),
    ),
    "9": (
        ("head", ("front skull", "back skull", "front neck", "back neck"), False, ()),
        ("front torso", ("upper chest", "lower chest", "upper belly", "lower belly"), False, (MIDLINE_REGION,)),
        ("back torso", ("inner upper back", "outer upper back", "middle back", "lower back", "butt"), False, ()),
        ("arm", ("front shoulder", "back shoulder", "front upper arm", "back upper arm", "front elbow",
                 "back elbow", "front forearm", "back forearm"), True, ()),
        ("hand", ("back of hand", "palm", "back of fingers", "palm side of fingers"), True, ()),
        ("leg", ("front upper thigh", "front lower thigh", "back upper thigh", "back lower thigh",
                 "front knee", "back knee", "front shin", "front lower leg", "back shin (calf)",
                 "back lower leg", "top of foot", "sole"), True, ()),
    ),
}


def _region_names() -> list[str]:
    names = [""] * NUM_REGIONS
    for left, right, area in SIDED_PAIRS:
        names[left], names[right] = f"left {area}", f"right {area}"
    for rid, name in MIDLINE_NAMES.items():
        names[rid] = name
    return names


def _region_mirror() -> np.ndarray:
    mirror = np.arange(NUM_REGIONS)
    for left, right, _ in SIDED_PAIRS:
        mirror[left], mirror[right] = right, left
    return mirror


REGION_NAMES: tuple[str, ...] = tuple(_region_names())
REGION_MIRROR: np.ndarray = _region_mirror()
REGION_MIRROR.setflags(write=False)
LEFT_REGIONS = tuple(left for left, _, _ in SIDED_PAIRS)
RIGHT_REGIONS = tuple(right for _, right, _ in SIDED_PAIRS)


@dataclasses.dataclass(frozen=True)
class Level:
    """One level of the region hierarchy.

    Attributes:
        names: name of each coarse region.
        members: fine region ids (0..74) of each coarse region.
        fine_to_coarse: (75,) coarse region id of each fine region.
    """

    names: list[str]
    members: list[list[int]]
    fine_to_coarse: np.ndarray

    @property
    def num_regions(self) -> int:
        return len(self.names)

    @property
    def mirror(self) -> np.ndarray:
        """Coarse region id of the mirror image of each coarse region."""
        return np.array([self.fine_to_coarse[REGION_MIRROR[m[0]]] for m in self.members])


def _build_level(key: str) -> Level:
    by_area = {area: (left, right) for left, right, area in SIDED_PAIRS}
    names: list[str] = []
    members: list[list[int]] = []
    for name, areas, sided, midline in _LEVEL_GROUPS[key]:
        if sided:
            for side, pick in (("left", 0), ("right", 1)):
                names.append(f"{side} {name}")
                members.append(sorted(by_area[a][pick] for a in areas))
        else:
            names.append(name)
            members.append(sorted([i for a in areas for i in by_area[a]] + list(midline)))
    fine_to_coarse = np.full(NUM_REGIONS, -1)
    for coarse, fine in enumerate(members):
        fine_to_coarse[fine] = coarse
    return Level(names, members, fine_to_coarse)


@functools.lru_cache(maxsize=1)
def region_levels() -> dict[str, Level]:
    """The 75 regions and their coarser levels of 37, 17 and 9 regions."""
    fine = Level(list(REGION_NAMES), [[i] for i in range(NUM_REGIONS)], np.arange(NUM_REGIONS))
    return {"75": fine, **{key: _build_level(key) for key in LEVEL_KEYS[1:]}}


def distinct_colors(count: int) -> np.ndarray:
    """(count, 3) uint8 colours: hues spread by the golden angle, varied lightness."""
    colors = []
    for i in range(count):
        hue = (i * 0.618033988749895) % 1.0
        lightness = (0.45, 0.62, 0.35, 0.72)[i % 4]
        saturation = (0.85, 0.65, 0.9, 0.55)[(i // 4) % 4]
        colors.append(colorsys.hls_to_rgb(hue, lightness, saturation))
    return np.round(np.array(colors).reshape(count, 3) * 255).astype(np.uint8)


# -- mirror maps and face/vertex conversions ---------------------------------


def face_mirror_from_vertex_mirror(
    faces: np.ndarray, vertex_mirror: np.ndarray, vertices: np.ndarray | None = None
) -> np.ndarray:
    """Mirrored face of each face: the face with the mirrored vertex set.

    Where the triangulation is not symmetric, the face whose centroid is
    nearest the mirrored centroid (needs ``vertices``). Raises if the result
    is not an involution.
    """
    faces = np.asarray(faces, dtype=np.int64)
    key_of = {tuple(f): i for i, f in enumerate(np.sort(faces, axis=1).tolist())}
    mirrored = np.sort(vertex_mirror[faces], axis=1).tolist()
    face_mirror = np.array([key_of.get(tuple(f), -1) for f in mirrored], dtype=np.int64)
    unmatched = np.flatnonzero(face_mirror < 0)
    if len(unmatched):
        if vertices is None:
            raise ContactLabError(f"{len(unmatched)} faces have no mirrored face; vertices are needed to match them")
        from scipy.spatial import cKDTree

        centroids = np.asarray(vertices, dtype=np.float64)[faces].mean(axis=1)
        mirrored_centroids = centroids[unmatched] * np.array([-1.0, 1.0, 1.0])
        _, nearest = cKDTree(centroids).query(mirrored_centroids)
        face_mirror[unmatched] = nearest
    if not np.array_equal(face_mirror[face_mirror], np.arange(len(faces))):
        raise ContactLabError("the face mirror map is not symmetric (the mesh is not left/right symmetric)")
    return face_mirror


def geometric_vertex_mirror(vertices: np.ndarray, tolerance: float = 2e-3) -> np.ndarray:
    """Mirror of each vertex across x = 0 by nearest position (metres)."""
    from scipy.spatial import cKDTree

    vertices = np.asarray(vertices, dtype=np.float64)
    dist, nearest = cKDTree(vertices).query(vertices * np.array([-1.0, 1.0, 1.0]))
    if dist.max() > tolerance or not np.array_equal(nearest[nearest], np.arange(len(vertices))):
        raise ContactLabError(
            f"the mesh is not left/right symmetric (largest mirror mismatch {dist.max() * 1000:.1f} mm)"
        )
    return nearest


def vertex_regions_from_faces(
    faces: np.ndarray, face_region: np.ndarray, num_vertices: int, face_mask: np.ndarray | None = None
) -> np.ndarray:
    """Region of each vertex: the most frequent region of its faces (ties: lowest id).

    ``face_mask`` limits the vote to some faces (a vertex none of whose
    faces is in the mask falls back to all of its faces).
    """
    faces = np.asarray(faces, dtype=np.int64)
    votes = np.zeros((num_vertices, NUM_REGIONS), dtype=np.int64)
    weight = np.ones(len(faces), dtype=np.int64) if face_mask is None else np.where(face_mask, 1000, 1)
    for corner in range(3):
        np.add.at(votes, (faces[:, corner], face_region), weight)
    if (votes.sum(axis=1) == 0).any():
        missing = int(np.flatnonzero(votes.sum(axis=1) == 0)[0])
        raise ContactLabError(f"vertex {missing} belongs to no face")
    return votes.argmax(axis=1)


def face_adjacency(faces: np.ndarray) -> np.ndarray:
    """(E, 2) pairs of faces that share an edge."""
    faces = np.asarray(faces, dtype=np.int64)
    corner_pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    keys = np.sort(corner_pairs, axis=1)
    owner = np.tile(np.arange(len(faces)), 3)
    order = np.lexsort((keys[:, 1], keys[:, 0]))
    keys, owner = keys[order], owner[order]
    same = (keys[1:] == keys[:-1]).all(axis=1)
    return np.stack([owner[:-1][same], owner[1:][same]], axis=1)


def fill_from_neighbours(faces: np.ndarray, face_region: np.ndarray, source: str | os.PathLike | None = None):
    """Faces without a region (-1) take the most frequent region of their edge neighbours, repeatedly."""
    face_region = face_region.copy()
    edges = face_adjacency(faces)
    edges = np.concatenate([edges, edges[:, ::-1]])
    while (face_region < 0).any():
        open_edges = edges[(face_region[edges[:, 0]] < 0) & (face_region[edges[:, 1]] >= 0)]
        if not len(open_edges):
            missing = int(np.flatnonzero(face_region < 0)[0])
            raise ContactLabError(f"face {missing} has no region and no neighbour with one", file=source)
        votes = np.zeros((len(face_region), NUM_REGIONS), dtype=np.int64)
        np.add.at(votes, (open_edges[:, 0], face_region[open_edges[:, 1]]), 1)
        filled = votes.sum(axis=1) > 0
        face_region[filled] = votes[filled].argmax(axis=1)
    return face_region


def face_regions_from_vertices(faces: np.ndarray, vertex_region: np.ndarray) -> np.ndarray:
    """Region of each face: the region of the majority of its vertices.

    With three different regions, the region of the face's first vertex.
    Vertices without a region are -1 and never win.
    """
    corners = vertex_region[np.asarray(faces, dtype=np.int64)]
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    region = np.where((b == c) & (b >= 0), b, a)
    region = np.where(region < 0, np.where(b >= 0, b, c), region)
    return region


# -- the scheme ----------------------------------------------------------------


class RegionScheme:
    """The 75 regions on one body topology (``model``: ``anny``, ``smplx``, ...)."""

    def __init__(
        self,
        model: str,
        face_region: np.ndarray,
        vertex_region: np.ndarray,
        face_mirror: np.ndarray | None = None,
        vertex_mirror: np.ndarray | None = None,
        *,
        source: str | os.PathLike | None = None,
        notes: Iterable[str] = (),
    ) -> None:
        self.model = model
        self.source = None if source is None else str(source)
        self.notes = tuple(notes)
        self._face_region = _readonly(np.asarray(face_region, dtype=np.int64))
        self._vertex_region = _readonly(np.asarray(vertex_region, dtype=np.int64))
        self._face_mirror = None if face_mirror is None else _readonly(np.asarray(face_mirror, dtype=np.int64))
        self._vertex_mirror = None if vertex_mirror is None else _readonly(np.asarray(vertex_mirror, dtype=np.int64))
        self._validate()
        self._faces_of = _group_indices(self._face_region)
        self._vertices_of = _group_indices(self._vertex_region)

    # -- constants of the scheme -------------------------------------------
    num_regions = NUM_REGIONS

    @property
    def names(self) -> list[str]:
        return list(REGION_NAMES)

    @property
    def mirror(self) -> np.ndarray:
        """(75,) the mirrored region of each region (50 is its own mirror)."""
        return REGION_MIRROR.copy()

    @property
    def levels(self) -> dict[str, Level]:
        return region_levels()

    # -- per-topology maps -------------------------------------------------
    @property
    def num_faces(self) -> int:
        return len(self._face_region)

    @property
    def num_vertices(self) -> int:
        return len(self._vertex_region)

    @property
    def face_region(self) -> np.ndarray:
        return self._face_region

    @property
    def vertex_region(self) -> np.ndarray:
        return self._vertex_region

    @property
    def face_mirror(self) -> np.ndarray | None:
        """(F,) the mirrored face of each face; None when unknown (loaded without vertices)."""
        return self._face_mirror

    @property
    def vertex_mirror(self) -> np.ndarray | None:
        """(V,) the mirrored vertex of each vertex; None when unknown."""
        return self._vertex_mirror

    @property
    def has_mirror(self) -> bool:
        return self._face_mirror is not None and self._vertex_mirror is not None

    def region_faces(self, region: int) -> np.ndarray:
        return self._faces_of[self._check_region(region)]

    def region_vertices(self, region: int) -> np.ndarray:
        """Vertices whose region is ``region`` (regions partition the vertices)."""
        return self._vertices_of[self._check_region(region)]

    def region_colors(self, level: str = "75") -> np.ndarray:
        """(n, 3) uint8 distinct colours of the regions of a level."""
        if level not in LEVEL_KEYS:
            raise ContactLabError(f"unknown region level {level!r} (known: {', '.join(LEVEL_KEYS)})")
        return distinct_colors(self.levels[level].num_regions)

    def to_export_dict(self) -> dict[str, Any]:
        """The JSON export: face map, mirrors, region names and coarse levels."""
        levels = self.levels
        return {
            "model": self.model,
            "faces": self.num_faces,
            "face_region": self._face_region.tolist(),
            "face_mirror": None if self._face_mirror is None else self._face_mirror.tolist(),
            "regions": [
                {"id": i, "name": REGION_NAMES[i], "mirror": int(REGION_MIRROR[i])} for i in range(NUM_REGIONS)
            ],
            "levels": {
                key: [
                    {"id": c, "name": levels[key].names[c], "members": list(levels[key].members[c])}
                    for c in range(levels[key].num_regions)
                ]
                for key in LEVEL_KEYS[1:]
            },
        }

    # -- loaders -----------------------------------------------------------
    @classmethod
    def from_table(cls, path: str | os.PathLike, model: str) -> "RegionScheme":
        """Read a table written by :func:`save_table` (the committed resources)."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except FileNotFoundError:
            raise ContactLabError("region table not found (run `contactlab regions build`)", file=path) from None
        except (OSError, ValueError, zipfile.BadZipFile) as exc:
            raise ContactLabError(f"not a readable region table ({exc})", file=path) from None
        for key in ("face_region", "vertex_region", "face_mirror", "vertex_mirror"):
            if key not in arrays:
                raise ContactLabError("missing array", file=path, field=key)
        return cls(model, arrays["face_region"], arrays["vertex_region"], arrays["face_mirror"],
                   arrays["vertex_mirror"], source=path)

    @classmethod
    def from_contact_regions_json(
        cls,
        path: str | os.PathLike,
        topology: str = "smplx",
        *,
        faces: np.ndarray,
        vertices: np.ndarray | None = None,
        fill_missing: bool = False,
    ) -> "RegionScheme":
        """The dataset's ``contact_regions.json`` (``rid_to_<topology>_fids``).

        The field is a list indexed by region id (or an object keyed by it)
        of facet id lists. ``faces`` (F, 3) is the topology's triangle list;
        with ``vertices`` (V, 3, in a frame where x = 0 is the body's plane
        of symmetry) the mirror maps are computed too. Faces of no region are
        an error, unless ``fill_missing``: then they take the region of their
        neighbours (noted in ``notes``).
        """
        path = Path(path)
        data = _read_json(path)
        field = f"rid_to_{topology}_fids"
        if not isinstance(data, dict) or field not in data:
            raise ContactLabError("missing field", file=path, field=field)
        faces = _check_faces(faces, path)
        mapping = _parse_region_map(data[field], len(faces), path, field, what="facet")
        face_region, notes = _assign(mapping, len(faces), path, field, what="face", allow_missing=fill_missing)
        if fill_missing:
            face_region = fill_from_neighbours(faces, face_region, path)
        num_vertices = int(faces.max()) + 1 if vertices is None else len(vertices)
        vertex_region = vertex_regions_from_faces(faces, face_region, num_vertices)
        face_mirror, vertex_mirror = _mirrors(faces, vertices, notes)
        return cls(topology, face_region, vertex_region, face_mirror, vertex_mirror, source=path, notes=notes)

    @classmethod
    def from_vertex_map(
        cls,
        path: str | os.PathLike,
        faces: np.ndarray,
        *,
        topology: str = "smplx",
        vertices: np.ndarray | None = None,
    ) -> "RegionScheme":
        """A map of region id to vertex ids (JSON object, or .npz with one array per region id);
        a face takes its vertices' majority region.

        Pickles are refused (:func:`read_vertex_map`): unpickling a file someone
        sent runs whatever code it holds.
        """
        path = Path(path)
        data = read_vertex_map(path)
        faces = _check_faces(faces, path)
        num_vertices = int(faces.max()) + 1 if vertices is None else len(vertices)
        mapping = _parse_region_map(data, num_vertices, path, None, what="vertex")
        vertex_region, notes = _assign(mapping, num_vertices, path, None, what="vertex", allow_missing=True)
        face_region = face_regions_from_vertices(faces, vertex_region)
        orphans = np.flatnonzero(face_region < 0)
        if len(orphans):
            raise ContactLabError(
                f"{len(orphans)} of {len(faces)} faces have no vertex in any region (first: face {int(orphans[0])})",
                file=path,
            )
        unlabelled = vertex_region < 0
        if unlabelled.any():
            vertex_region[unlabelled] = vertex_regions_from_faces(faces, face_region, num_vertices)[unlabelled]
        face_mirror, vertex_mirror = _mirrors(faces, vertices, notes)
        return cls(topology, face_region, vertex_region, face_mirror, vertex_mirror, source=path, notes=notes)

    # -- helpers -----------------------------------------------------------
    def _check_region(self, region: int) -> int:
        if not 0 <= int(region) < NUM_REGIONS:
            raise ContactLabError(f"region id {region} is out of range 0..{NUM_REGIONS - 1}")
        return int(region)

    def _validate(self) -> None:
        for field, values in (("face_region", self._face_region), ("vertex_region", self._vertex_region)):
            if values.ndim != 1 or len(values) == 0:
                raise ContactLabError("must be a non-empty list of region ids", file=self.source, field=field)
            if values.min() < 0 or values.max() >= NUM_REGIONS:
                bad = int(values[(values < 0) | (values >= NUM_REGIONS)][0])
                raise ContactLabError(f"region id {bad} out of range 0..74", file=self.source, field=field)
        for field, values, size in (
            ("face_mirror", self._face_mirror, self.num_faces),
            ("vertex_mirror", self._vertex_mirror, self.num_vertices),
        ):
            if values is None:
                continue
            if values.shape != (size,) or values.min() < 0 or values.max() >= size:
                raise ContactLabError(f"must map each of the {size} elements to one of them", file=self.source,
                                      field=field)
            if not np.array_equal(values[values], np.arange(size)):
                raise ContactLabError("mirror of the mirror is not the identity", file=self.source, field=field)

    def __repr__(self) -> str:
        return f"RegionScheme({self.model!r}, {self.num_faces} faces, {self.num_vertices} vertices)"


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _group_indices(labels: np.ndarray) -> list[np.ndarray]:
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(NUM_REGIONS + 1))
    return [_readonly(order[bounds[r]:bounds[r + 1]]) for r in range(NUM_REGIONS)]


PICKLE_SUFFIXES = (".pkl", ".pickle")
CONVERT_PICKLE = ("python -c \"import json, pickle, sys; m = pickle.load(open(sys.argv[1], 'rb')); "
                  "json.dump({int(k): [int(v) for v in m[k]] for k in m}, open(sys.argv[2], 'w'))\" IN.pkl OUT.json")


def read_vertex_map(path: Path) -> Any:
    """Region id -> vertex ids from a .json object or an .npz (``allow_pickle=False``); never a pickle."""
    suffix = path.suffix.lower()
    if suffix in PICKLE_SUFFIXES:
        raise ContactLabError(
            "pickle files are not read: unpickling runs any code the file holds. If you trust the file, "
            f"convert it to JSON once where you trust it, e.g. {CONVERT_PICKLE}", file=path)
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                return {key: data[key] for key in data.files}
        except FileNotFoundError:
            raise ContactLabError("file not found", file=path) from None
        except (OSError, ValueError, zipfile.BadZipFile) as exc:
            raise ContactLabError(f"not a readable .npz of integer arrays ({exc})", file=path) from None
    return _read_json(path)


def _read_json(path: Path) -> Any:
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        raise ContactLabError("file not found", file=path) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ContactLabError(f"not a readable JSON file ({exc})", file=path) from None


def _check_faces(faces: np.ndarray, path: Path) -> np.ndarray:
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0 or faces.min() < 0:
        raise ContactLabError(f"faces must be an (F, 3) array of vertex ids, got shape {faces.shape}", file=path)
    return faces.astype(np.int64)


def _parse_region_map(
    data: Any, size: int, path: Path, field: str | None, *, what: str
) -> dict[int, np.ndarray]:
    """Region id -> element ids, checked: ids 0..74, elements within 0..size-1.

    ``data`` maps region ids to id lists, or is a list indexed by region id
    (the dataset's ``contact_regions.json`` stores lists).
    """
    if isinstance(data, (list, tuple)):
        data = dict(enumerate(data))
    if not isinstance(data, Mapping):
        raise ContactLabError(f"must map region ids to lists of {what} ids", file=path, field=field)
    mapping: dict[int, np.ndarray] = {}
    for key, ids in data.items():
        try:
            region = int(key)
        except (TypeError, ValueError):
            raise ContactLabError(f"region id {key!r} is not a number", file=path, field=field) from None
        if not 0 <= region < NUM_REGIONS:
            raise ContactLabError(f"region id {region} out of range 0..74", file=path, field=field)
        try:
            array = np.asarray(ids, dtype=np.int64).reshape(-1)
        except (TypeError, ValueError):
            raise ContactLabError(f"region {region}: {what} ids are not integers", file=path, field=field) from None
        bad = array[(array < 0) | (array >= size)]
        if len(bad):
            raise ContactLabError(
                f"region {region}: {what} id {int(bad[0])} out of range 0..{size - 1}", file=path, field=field
            )
        mapping[region] = array
    return mapping


def _assign(
    mapping: dict[int, np.ndarray], size: int, path: Path, field: str | None, *, what: str,
    allow_missing: bool = False,
) -> tuple[np.ndarray, list[str]]:
    """Label array from region -> ids (-1: none); an element listed twice keeps the lower region id."""
    plural = {"face": "faces", "vertex": "vertices"}[what]
    labels = np.full(size, -1, dtype=np.int64)
    notes = []
    for region in sorted(mapping, reverse=True):
        labels[mapping[region]] = region
    counts = np.zeros(size, dtype=np.int64)
    for ids in mapping.values():
        np.add.at(counts, np.unique(ids), 1)
    if (counts > 1).any():
        notes.append(f"{int((counts > 1).sum())} {plural} are listed in several regions; each kept its lowest id")
    missing = np.flatnonzero(labels < 0)
    if len(missing) and allow_missing:
        fix = "their faces' region" if what == "vertex" else "their neighbours' region"
        notes.append(f"{len(missing)} {plural} are in no region; they take {fix}")
    elif len(missing):
        hint = " (fill_missing=True gives them their neighbours' region)" if what == "face" else ""
        raise ContactLabError(
            f"{len(missing)} of {size} {plural} belong to no region (first: {what} {int(missing[0])}){hint}",
            file=path,
            field=field,
        )
    absent = sorted(set(range(NUM_REGIONS)) - set(mapping))
    if absent:
        notes.append(f"regions without any {what}: {absent}")
    return labels, notes


def _mirrors(
    faces: np.ndarray, vertices: np.ndarray | None, notes: list[str]
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Geometric mirror maps when vertices are given and the mesh is symmetric (else a note)."""
    if vertices is None:
        return None, None
    try:
        vertex_mirror = geometric_vertex_mirror(vertices)
        return face_mirror_from_vertex_mirror(faces, vertex_mirror, vertices), vertex_mirror
    except ContactLabError as exc:
        notes.append(f"no mirror maps: {exc}")
        return None, None


# -- committed tables ------------------------------------------------------------


def table_path(model: str) -> Path:
    """The committed table of a model shipped with ContactLab (Anny)."""
    return paths.resources_dir() / f"regions_{model}.npz"


def user_table_path(model: str) -> Path:
    """Where ``contactlab regions import`` keeps a user's official map (SMPL-X)."""
    return paths.data_dir() / "regions" / f"regions_{model}.npz"


def save_table(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> None:
    """Write arrays as an ``.npz`` with fixed timestamps: same content, same bytes."""
    from contactlab.atomic import atomic_path

    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for name in sorted(arrays):
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, np.ascontiguousarray(arrays[name]), allow_pickle=False)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                archive.writestr(info, buffer.getvalue(), compresslevel=9)


def scheme_arrays(scheme: RegionScheme) -> dict[str, np.ndarray]:
    """The arrays of a committed table, in their stored dtypes (mirror maps required)."""
    if not scheme.has_mirror:
        raise ContactLabError(f"the {scheme.model} regions have no mirror maps to store", file=scheme.source)
    return {
        "format": np.array(TABLE_FORMAT, dtype=np.int32),
        "face_region": scheme.face_region.astype(np.int8),
        "vertex_region": scheme.vertex_region.astype(np.int8),
        "face_mirror": scheme.face_mirror.astype(np.int32),
        "vertex_mirror": scheme.vertex_mirror.astype(np.int32),
    }


@functools.lru_cache(maxsize=8)
def load_region_scheme(model: str = "anny") -> RegionScheme:
    """The regions of a body model's topology (cached): the committed table, else
    the map the user imported with ``contactlab regions import``."""
    for path in (table_path(model), user_table_path(model)):
        if path.exists():
            return RegionScheme.from_table(path, model)
    raise ContactLabError(
        f"no region map for body model {model!r}: import the dataset's contact_regions.json "
        f"with `contactlab regions import FILE --model {model} --model-path DIR`",
        file=user_table_path(model),
    )


__all__ = [
    "NUM_REGIONS",
    "MIDLINE_REGION",
    "LEVEL_KEYS",
    "SIDED_PAIRS",
    "REGION_NAMES",
    "REGION_MIRROR",
    "LEFT_REGIONS",
    "RIGHT_REGIONS",
    "Level",
    "RegionScheme",
    "load_region_scheme",
    "region_levels",
    "distinct_colors",
    "save_table",
    "table_path",
    "user_table_path",
]
