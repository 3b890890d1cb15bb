"""Fitting an image's persons in independent groups: grouping, sub-problems, merged results, starts."""

from __future__ import annotations

import dataclasses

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


def test_start_survivors_are_the_starts_within_the_margin_of_the_best():
    from contactlab.fit.fitter import start_survivors

    assert start_survivors([0.2, 0.25, 0.29, 0.31, float("nan")], 0.5) == [0, 1, 2]
    assert start_survivors([0.4, 0.2], 0.0) == [1]
    assert start_survivors([float("inf"), float("nan")], 0.5) == [0, 1]  # nothing to compare: all go on


def _scene_problem(anny):
    from fit_scene import make_scene, stand_in_regions

    regions, vertex_region = stand_in_regions(anny)
    scene = make_scene(anny, regions, vertex_region, seed=1)
    problem = FitProblem(keypoints=scene.keypoints, camera=scene.camera, region_pairs=scene.region_pairs,
                         facet_pairs=scene.facet_pairs)  # no start: the plausible starts are tried
    return problem, regions


def test_advancing_then_running_is_the_same_fit_as_one_run(anny):
    import torch

    from fit_scene import short_config

    problem, regions = _scene_problem(anny)
    straight = Fitter(anny, problem, short_config(10, 6), region_vertices=regions)
    straight.run()
    paused = Fitter(anny, problem, short_config(10, 6), region_vertices=regions)
    assert not paused.advance(7)
    assert paused.iteration == 7 and not paused.done
    paused.run()
    assert paused.iteration == straight.iteration and paused.final_criterion == straight.final_criterion
    for name in ("transl", "body_pose", "shape", "global_orient"):
        assert torch.equal(getattr(paused.params, name), getattr(straight.params, name))


def test_pruning_drops_a_start_far_behind_and_keeps_the_start_a_full_run_chooses(anny):
    import torch

    from contactlab.fit.fitter import StartPruning, fit_from_best_start, chosen_start
    from fit_scene import short_config

    problem, regions = _scene_problem(anny)
    config, after = dataclasses.replace(short_config(10, 6), limb_starts=False), 8  # the rest starts only
    starts = plausible_starts(anny, problem)
    assert len(starts) >= 2
    fitters = [Fitter(anny, dataclasses.replace(problem, flip_facing=f, depth_order=o), config, region_vertices=regions)
               for f, o in starts]
    for fitter in fitters:
        fitter.run()
    early = [min(h["criterion"] for h in fitter.history[:after]) for fitter in fitters]
    ratios = np.asarray(early) / min(early)
    winner = fitters.index(chosen_start(anny, fitters))  # the start a full run keeps
    assert ratios[winner] < ratios.max()  # decidable here: some start is further behind than the winner
    margin = (ratios[winner] + ratios.max()) / 2 - 1.0

    def counted(events):
        return lambda event: events.append(event)

    full_events, pruned_events = [], []
    full = fit_from_best_start(anny, problem, config, region_vertices=regions, pruning=None,
                               callback=counted(full_events))
    pruned = fit_from_best_start(anny, problem, config, region_vertices=regions, callback=counted(pruned_events),
                                 pruning=StartPruning(after=after, since=0, margin=margin))
    assert len(pruned_events) < len(full_events)  # the start far behind stopped after `after` steps
    # The same start's fit: equal up to float order (a batch of fewer starts may take other CPU
    # kernels: bit-for-bit on one machine, last-bit differences on an AVX-512 one); another start
    # would differ by centimetres and radians.
    for name in ("transl", "body_pose", "shape", "global_orient"):
        torch.testing.assert_close(getattr(pruned.params, name), getattr(full.params, name), atol=1e-4, rtol=0)
        torch.testing.assert_close(getattr(full.params, name), getattr(fitters[winner].params, name), atol=1e-4, rtol=0)


def _starts(anny, problem, config, regions):
    return [Fitter(anny, dataclasses.replace(problem, flip_facing=f, depth_order=o), config, region_vertices=regions)
            for f, o in plausible_starts(anny, problem)]


def test_a_batched_group_reaches_each_starts_lone_criterion_and_chooses_the_same_start(anny):
    from contactlab.fit.fitter import advance_together, chosen_start
    from fit_scene import short_config

    problem, regions = _scene_problem(anny)
    config = short_config(10, 6)
    alone = _starts(anny, problem, config, regions)
    for fitter in alone:
        fitter.run()
    together = _starts(anny, problem, config, regions)
    assert len(together) >= 2
    advance_together(together)
    assert all(f.done and f.iteration == g.iteration for f, g in zip(together, alone))
    np.testing.assert_allclose([f.final_criterion for f in together], [f.final_criterion for f in alone], rtol=1e-4)
    assert together.index(chosen_start(anny, together)) == alone.index(chosen_start(anny, alone))
    for f, g in zip(together, alone):
        # 0.5 mm: a batched forward's last bits can pick another of the contact term's near-tied closest pairs
        np.testing.assert_allclose(f.params.transl.numpy(), g.params.transl.numpy(), atol=5e-4)


def test_starts_in_different_stages_step_together_as_they_step_alone(anny):
    # a start already in stage 2 (shape frozen) and one still in stage 1 share each step
    from contactlab.fit.fitter import advance_together
    from fit_scene import short_config

    problem, regions = _scene_problem(anny)
    configs = [short_config(3, 8), short_config(8, 3)]
    alone = [Fitter(anny, problem, c, region_vertices=regions) for c in configs]
    for fitter in alone:
        fitter.run()
    together = [Fitter(anny, problem, c, region_vertices=regions) for c in configs]
    advance_together(together)
    np.testing.assert_allclose([f.final_criterion for f in together], [f.final_criterion for f in alone], rtol=1e-4)
    assert [len(f.history) for f in together] == [11, 11]
    assert [h["stage"] for h in together[0].history] == [0] * 3 + [1] * 8


class _CountingBody:
    """The body model, recording the batch size of every forward that needs a gradient."""

    def __init__(self, model) -> None:
        self._model, self.batches = model, []

    def __getattr__(self, name):
        return getattr(self._model, name)

    def forward(self, params):
        out = self._model.forward(params)
        if out.vertices.requires_grad:
            self.batches.append(params.batch_size)
        return out


def test_a_pruned_start_leaves_the_batch(anny):
    from contactlab.fit.fitter import StartPruning, fit_from_best_start
    from fit_scene import short_config

    problem, regions = _scene_problem(anny)
    config, after = dataclasses.replace(short_config(10, 6), limb_starts=False), 8  # the rest starts only
    body = _CountingBody(anny)
    starts = len(plausible_starts(anny, problem))
    events = []
    fit_from_best_start(body, problem, config, region_vertices=regions, callback=events.append,
                        pruning=StartPruning(after=after, since=0, margin=0.0))  # only the best goes on
    assert body.batches[:after] == [2 * starts] * after  # every start's two bodies in one forward per step
    assert body.batches[after:] == [2] * 8  # then the one kept start alone, to its 16 steps
    steps = {s: max(e.iteration for e in events if e.start == s) for s in {e.start for e in events}}
    assert sorted(steps.values()) == [after] * (starts - 1) + [16]
