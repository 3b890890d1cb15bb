"""The annotation of one pair of people, as Qt-free immutable value objects.

A :class:`PairAnnotation` is what commands change and the store persists: the
two persons (their ids inside the image), the contact class, a free-text
description, a comment and the correspondences. A :class:`Correspondence` is
one contact between a point of person A and a point of person B, known at
region level (the 75 regions) and, when the annotator clicked facets, at
facet level (face and nearest vertex on each body).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Iterable, Protocol, Sequence

import numpy as np

from contactlab.annotate.regions import NUM_REGIONS, load_region_scheme
from contactlab.errors import ContactLabError

CONTACT_CLASSES = {0: "no contact", 1: "uncertain", 2: "contact"}
# A new pair's class before the annotator chooses one; exports never write it as a class.
UNSET_CLASS = -1

# Face and vertex counts of the known topologies, used when no region scheme
# can be loaded for a topology (its scheme's own figures win otherwise).
TOPOLOGY_SIZES = {"anny": (27420, 13718), "smplx": (20908, 10475)}


class MirrorScheme(Protocol):
    """What :meth:`Correspondence.mirrored` needs of a region scheme."""

    mirror: np.ndarray  # (75,) region id of the left-right mirror region
    face_mirror: np.ndarray  # (F,) face id of the mirror face


@functools.lru_cache(maxsize=16)
def topology_size(topology: str) -> tuple[int, int] | None:
    """(faces, vertices) of ``topology``, from its region scheme when one loads; None if unknown."""
    try:
        scheme = load_region_scheme(topology)
        return int(scheme.num_faces), int(scheme.num_vertices)
    except ContactLabError:
        return TOPOLOGY_SIZES.get(topology)


def _optional_int(value: Any, field: str) -> int | None:
    if value is None or type(value) is int:
        return value
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ContactLabError(f"must be an integer or null, got {value!r}", field=field)
    return int(value)


def _plain(c: "Correspondence") -> bool:
    """Fast check that a correspondence is already valid (plain ints in range, or None)."""
    if type(c.region_a) is not int or type(c.region_b) is not int:
        return False
    if not (0 <= c.region_a < NUM_REGIONS and 0 <= c.region_b < NUM_REGIONS):
        return False
    return all(v is None or (type(v) is int and v >= 0) for v in (c.face_a, c.face_b, c.vertex_a, c.vertex_b))


@dataclasses.dataclass(frozen=True)
class Correspondence:
    """One contact: region (and optionally facet and nearest vertex) on A and on B.

    Attributes:
        region_a, region_b: region ids (0..74) on person A and person B.
        face_a, face_b: facet ids on each body, or None when known at region level only.
        vertex_a, vertex_b: nearest vertex of each facet, or None.
    """

    region_a: int
    region_b: int
    face_a: int | None = None
    face_b: int | None = None
    vertex_a: int | None = None
    vertex_b: int | None = None

    def __post_init__(self) -> None:
        if _plain(self):
            return
        for name in ("region_a", "region_b"):
            value = _optional_int(getattr(self, name), name)
            if value is None or not 0 <= value < NUM_REGIONS:
                raise ContactLabError(f"region id {getattr(self, name)!r} is not in 0..{NUM_REGIONS - 1}", field=name)
            object.__setattr__(self, name, value)
        for name in ("face_a", "face_b", "vertex_a", "vertex_b"):
            value = _optional_int(getattr(self, name), name)
            if value is not None and value < 0:
                raise ContactLabError(f"id {value} is negative", field=name)
            object.__setattr__(self, name, value)

    @property
    def facet_level(self) -> bool:
        """True when both facets are known."""
        return self.face_a is not None and self.face_b is not None

    def region_level(self) -> "Correspondence":
        """The same contact without its facets and vertices."""
        return Correspondence(self.region_a, self.region_b)

    def swapped(self) -> "Correspondence":
        """The same contact seen with A and B exchanged."""
        return Correspondence(self.region_b, self.region_a, self.face_b, self.face_a, self.vertex_b, self.vertex_a)

    def mirrored(self, scheme: MirrorScheme) -> "Correspondence":
        """The left-right mirror image (both bodies mirrored), via ``scheme``'s maps.

        Faces map through ``scheme.face_mirror``; vertices through
        ``scheme.vertex_mirror`` when the scheme has one, else they are dropped.
        """
        vertex_mirror = getattr(scheme, "vertex_mirror", None)

        def face(f: int | None) -> int | None:
            return None if f is None else int(scheme.face_mirror[f])

        def vertex(v: int | None) -> int | None:
            return None if v is None or vertex_mirror is None else int(vertex_mirror[v])

        return Correspondence(
            int(scheme.mirror[self.region_a]),
            int(scheme.mirror[self.region_b]),
            face(self.face_a),
            face(self.face_b),
            vertex(self.vertex_a),
            vertex(self.vertex_b),
        )

    def validate(self, num_faces: int, num_vertices: int) -> None:
        """Refuse facet or vertex ids outside a topology of the given size."""
        for name in ("face_a", "face_b"):
            value = getattr(self, name)
            if value is not None and value >= num_faces:
                raise ContactLabError(f"face id {value} is out of range (the topology has {num_faces} faces)", field=name)
        for name in ("vertex_a", "vertex_b"):
            value = getattr(self, name)
            if value is not None and value >= num_vertices:
                raise ContactLabError(
                    f"vertex id {value} is out of range (the topology has {num_vertices} vertices)", field=name
                )

    def to_dict(self) -> dict[str, int | None]:
        # Field by field: dataclasses.asdict deep-copies recursively, and every stored edit calls this per correspondence.
        return {"region_a": self.region_a, "region_b": self.region_b, "face_a": self.face_a, "face_b": self.face_b,
                "vertex_a": self.vertex_a, "vertex_b": self.vertex_b}

    @classmethod
    def trusted(cls, region_a: int, region_b: int, face_a: int | None, face_b: int | None,
                vertex_a: int | None, vertex_b: int | None) -> "Correspondence":
        """Build without checks: only for values the store validated when it wrote them."""
        corr = object.__new__(cls)
        corr.__dict__.update(region_a=region_a, region_b=region_b, face_a=face_a, face_b=face_b,
                             vertex_a=vertex_a, vertex_b=vertex_b)
        return corr

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Correspondence":
        if not isinstance(data, dict):
            raise ContactLabError("a correspondence must be an object")
        return cls(**{f.name: data.get(f.name) for f in dataclasses.fields(cls)})


@dataclasses.dataclass(frozen=True)
class PairAnnotation:
    """Everything annotated about one pair of people in one image.

    Attributes:
        person_a, person_b: ids of the two persons inside their image (FlickrCI3D
            ``person_ids``); A's regions are the rows of :meth:`contact_map`.
        contact_class: 0 no contact, 1 uncertain, 2 contact, or :data:`UNSET_CLASS`
            (-1) until the annotator chooses one.
        description: free text about the interaction, naming the roles "person A"
            and "person B".
        comment: the annotator's note.
        correspondences: the contacts, in the order they were made.
        annotator: who made the annotation.
    """

    person_a: int
    person_b: int
    contact_class: int = 2
    description: str = ""
    comment: str = ""
    correspondences: tuple[Correspondence, ...] = ()
    annotator: str = ""

    def __post_init__(self) -> None:
        for name in ("person_a", "person_b"):
            value = _optional_int(getattr(self, name), name)
            if value is None or value < 0:
                raise ContactLabError(f"person id {getattr(self, name)!r} must be a non-negative integer", field=name)
            object.__setattr__(self, name, value)
        if self.person_a == self.person_b:
            raise ContactLabError(f"a pair needs two different persons, got {self.person_a} twice", field="person_ids")
        cls_value = _optional_int(self.contact_class, "contact_class")
        if cls_value not in CONTACT_CLASSES and cls_value != UNSET_CLASS:
            raise ContactLabError(f"contact class {self.contact_class!r} is not 0, 1 or 2 (or -1: unset)",
                                  field="contact_class")
        object.__setattr__(self, "contact_class", cls_value)
        for name in ("description", "comment", "annotator"):
            if not isinstance(getattr(self, name), str):
                raise ContactLabError(f"must be a string, got {getattr(self, name)!r}", field=name)
        corrs = tuple(self.correspondences)
        if not all(isinstance(c, Correspondence) for c in corrs):
            raise ContactLabError("correspondences must be Correspondence objects", field="correspondences")
        object.__setattr__(self, "correspondences", corrs)

    def replace(self, **changes: Any) -> "PairAnnotation":
        return dataclasses.replace(self, **changes)

    def with_correspondence(self, correspondence: Correspondence) -> "PairAnnotation":
        """A copy with ``correspondence`` appended."""
        return self.replace(correspondences=self.correspondences + (correspondence,))

    def without_correspondence(self, index: int) -> "PairAnnotation":
        """A copy without the correspondence at ``index``."""
        if not 0 <= index < len(self.correspondences):
            raise ContactLabError(f"no correspondence {index} (the pair has {len(self.correspondences)})")
        corrs = self.correspondences[:index] + self.correspondences[index + 1 :]
        return self.replace(correspondences=corrs)

    def swapped(self) -> "PairAnnotation":
        """The same annotation with A and B exchanged (the description's roles too)."""
        return self.replace(
            person_a=self.person_b,
            person_b=self.person_a,
            description=swap_roles(self.description),
            correspondences=tuple(c.swapped() for c in self.correspondences),
        )

    def mirrored(self, scheme: MirrorScheme) -> "PairAnnotation":
        """The left-right mirror image of the annotation (as for a flipped image)."""
        return self.replace(correspondences=tuple(c.mirrored(scheme) for c in self.correspondences))

    def region_pairs(self) -> list[tuple[int, int]]:
        """The distinct (region on A, region on B) pairs, in first-made order."""
        return list(dict.fromkeys((c.region_a, c.region_b) for c in self.correspondences))

    def contact_map(self) -> np.ndarray:
        """(75, 75) bool matrix C[r_a, r_b]: rows are regions of A, columns of B."""
        out = np.zeros((NUM_REGIONS, NUM_REGIONS), dtype=bool)
        for a, b in self.region_pairs():
            out[a, b] = True
        return out

    def validate_topology(self, num_faces: int, num_vertices: int) -> None:
        """Refuse correspondences whose facets or vertices do not fit the topology."""
        for index, corr in enumerate(self.correspondences):
            try:
                corr.validate(num_faces, num_vertices)
            except ContactLabError as exc:
                raise ContactLabError(exc.message, entry=f"correspondence {index}", field=exc.field) from None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (the store's history keeps these)."""
        out = {field.name: getattr(self, field.name) for field in dataclasses.fields(self)}
        out["correspondences"] = [c.to_dict() for c in self.correspondences]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PairAnnotation":
        if not isinstance(data, dict):
            raise ContactLabError("a pair annotation must be an object")
        corrs = data.get("correspondences", [])
        if not isinstance(corrs, list):
            raise ContactLabError("must be a list", field="correspondences")
        return cls(
            person_a=data.get("person_a"),
            person_b=data.get("person_b"),
            contact_class=data.get("contact_class", 2),
            description=data.get("description", ""),
            comment=data.get("comment", ""),
            correspondences=tuple(Correspondence.from_dict(c) for c in corrs),
            annotator=data.get("annotator", ""),
        )


_ROLE_WORDS = {"A": "B", "B": "A", "a": "b", "b": "a"}


def swap_roles(text: str) -> str:
    """Exchange the roles A and B in a description.

    Rewrites "person A" / "person B" (any case of "person") and "A's" /
    "B's", in one pass; "persons A and B" and the article "A" are left alone.
    """
    import re

    def swap(match: re.Match) -> str:
        prefix, role, suffix = match.group(1) or "", match.group(2) or match.group(3), match.group(4) or ""
        return f"{prefix}{_ROLE_WORDS[role]}{suffix}"

    pattern = r"\b(?:([Pp]erson\s+|PERSON\s+)([AB])\b|([AB])('s)\b)"
    return re.sub(pattern, swap, text)


def contact_maps(annotations: Iterable[PairAnnotation]) -> np.ndarray:
    """(N, 75, 75) bool stack of :meth:`PairAnnotation.contact_map`."""
    maps = [a.contact_map() for a in annotations]
    return np.stack(maps) if maps else np.zeros((0, NUM_REGIONS, NUM_REGIONS), dtype=bool)


def correspondences_from_lists(
    face_id: Sequence, vertex_id: Sequence, region_id: Sequence, *, facets: bool
) -> tuple[Correspondence, ...]:
    """Correspondences from a FlickrCI3D topology block's three lists.

    With ``facets`` False, only the regions are kept. A facet or vertex of
    -1 means "not known" and becomes None.
    """

    def known(value: Any) -> Any:
        return None if value == -1 else value

    out = []
    for k, regions in enumerate(region_id):
        faces = face_id[k] if facets else (None, None)
        vertices = vertex_id[k] if facets else (None, None)
        out.append(
            Correspondence(
                regions[0], regions[1], known(faces[0]), known(faces[1]), known(vertices[0]), known(vertices[1])
            )
        )
    return tuple(out)
