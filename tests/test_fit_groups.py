"""Fitting an image's persons in independent groups: grouping, sub-problems, merged results, starts."""

from __future__ import annotations

import numpy as np

from contactlab.fit.camera import Camera
from contactlab.fit.fitter import Fitter, _same_start, group_problem, person_groups, plausible_starts
from contactlab.fit.problem import FitProblem


def _problem(num_people: int, region_people, **changes) -> FitProblem:
    keypoints = [np.tile([[100.0 + 10 * p, 200.0, 0.9]], (25, 1)) for p in range(num_people)]
    region_people = np.asarray(region_people, dtype=np.int64).reshape(-1, 2)
    return FitProblem(keypoints=keypoints, camera=Camera.default(640, 480),
                      region_pairs=[(n, n + 1) for n in range(len(region_people))], region_people=region_people,
                      **changes)


def test_persons_linked_by_correspondences_form_one_group():
    assert person_groups(_problem(2, [])) == [[0, 1]]
    assert person_groups(_problem(5, [(1, 2), (3, 4), (0, 1)])) == [[0, 1, 2], [3, 4]]
    assert person_groups(_problem(4, [(0, 3), (3, 1), (2, 1)])) == [[0, 1, 2, 3]]
    # a person without any correspondence joins the first group (a group needs two bodies)
    assert person_groups(_problem(5, [(3, 4), (0, 1)])) == [[0, 1, 2], [3, 4]]


def test_group_problem_keeps_its_persons_rows_and_hints_renumbered():
    problem = _problem(5, [(1, 2), (4, 3), (0, 1)], flip_facing=(3, 0), depth_order=((4, 3), (1, 2)))
    sub = group_problem(problem, [3, 4])
    assert len(sub.keypoints) == 2 and sub.keypoints[0][0, 0] == 130.0
    assert sub.region_pairs.tolist() == [[1, 2]] and sub.region_people.tolist() == [[1, 0]]
    assert sub.flip_facing == (0,) and sub.depth_order == ((1, 0),)
    rest = group_problem(problem, [0, 1, 2])
    assert rest.region_pairs.tolist() == [[0, 1], [2, 3]] and rest.region_people.tolist() == [[1, 2], [0, 1]]
    assert rest.flip_facing == (0,) and rest.depth_order == ((1, 2),)


def test_identical_starts_are_recognised(anny):
    problem = _problem(2, [(0, 1)])
    starts = plausible_starts(anny, problem)
    fitters = [Fitter(anny, problem.__class__(**{**problem.__dict__, "flip_facing": f, "depth_order": o}))
               for f, o in starts]
    assert _same_start(fitters[0], fitters[0])
    # side by side at the same depth: "0 in front" and "1 in front" are different starts
    assert not _same_start(fitters[0], fitters[1])


def test_every_start_of_every_group_reports_its_persons_and_a_raise_stops_the_fit(anny):
    import pytest

    from contactlab.fit.fitter import fit_from_best_start
    from fit_scene import short_config

    problem = _problem(4, [(0, 1), (2, 3)])
    seen: list[tuple[int, ...] | None] = []
    fit_from_best_start(anny, problem, short_config(2, 1), callback=lambda event: seen.append(event.persons))
    assert set(seen) == {(0, 1), (2, 3)}  # both groups are drawn, each event names whose bodies it holds
    assert seen.count((0, 1)) > 3  # more than one start's steps (the live window shows each start tried)

    class Stop(Exception):
        pass

    def stop(_event):
        raise Stop

    with pytest.raises(Stop):  # the window's cancel: raising from the callback stops the fit at once
        fit_from_best_start(anny, problem, short_config(2, 1), callback=stop)
