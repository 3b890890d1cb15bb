"""Pair annotation value objects: swap, mirror, contact map, role swapping."""

from __future__ import annotations

import numpy as np
import pytest

from contactlab.annotate.signature import Correspondence, PairAnnotation, swap_roles
from contactlab.errors import ContactLabError


class TinyScheme:
    mirror = np.array([1, 0] + list(range(2, 75)))
    face_mirror = np.array([3, 2, 1, 0])


def test_swapped_exchanges_persons_regions_and_roles():
    a = PairAnnotation(2, 5, description="Person A holds person B's hand; B's arm rests",
                       correspondences=(Correspondence(1, 7, 0, 3, 10, 11),))
    s = a.swapped()
    assert (s.person_a, s.person_b) == (5, 2)
    assert s.correspondences == (Correspondence(7, 1, 3, 0, 11, 10),)
    assert s.description == "Person B holds person A's hand; A's arm rests"
    assert s.swapped() == a
    assert s.contact_map()[7, 1] and not s.contact_map()[1, 7]


def test_mirrored_maps_regions_and_faces():
    a = PairAnnotation(0, 1, correspondences=(Correspondence(0, 2, 1, 3, 5, 6),))
    m = a.mirrored(TinyScheme())
    assert m.correspondences == (Correspondence(1, 2, 2, 0, None, None),)


def test_contact_map_is_distinct_region_pairs():
    a = PairAnnotation(0, 1, correspondences=(Correspondence(3, 4), Correspondence(3, 4, 1, 1), Correspondence(9, 0)))
    cmap = a.contact_map()
    assert cmap.shape == (75, 75) and cmap.dtype == bool
    assert cmap.sum() == 2 and cmap[3, 4] and cmap[9, 0]
    assert a.region_pairs() == [(3, 4), (9, 0)]


def test_dict_round_trip_and_validation():
    a = PairAnnotation(0, 1, 1, "d", "c", (Correspondence(3, 4, 5, 6, 7, 8),), "ann")
    assert PairAnnotation.from_dict(a.to_dict()) == a
    with pytest.raises(ContactLabError, match="two different persons"):
        PairAnnotation(1, 1)
    with pytest.raises(ContactLabError, match="integer"):
        Correspondence("3", 4)


def test_swap_roles_leaves_the_article_alone():
    assert swap_roles("A man and person B.") == "A man and person A."


def test_mirrored_with_the_anny_scheme_is_an_involution():
    from contactlab.annotate.regions import load_region_scheme

    scheme = load_region_scheme("anny")
    face = 1234
    region = int(scheme.face_region[face])
    corr = Correspondence(region, 7, face, None, int(scheme.vertex_mirror[5]), None)
    a = PairAnnotation(0, 1, correspondences=(corr,))
    m = a.mirrored(scheme)
    assert m.correspondences[0].region_a == scheme.mirror[region]
    assert m.correspondences[0].face_a == scheme.face_mirror[face]
    assert scheme.face_region[m.correspondences[0].face_a] == m.correspondences[0].region_a
    assert m.mirrored(scheme) == a
