"""The streaming two-person fitter: step by step, cancellable, restartable.

``Fitter(model, problem, config)`` owns the parameters of the people (two
for a pair, every person of an image's pairs for an image) and one Adam
optimizer that runs through both stages (a stage change freezes the shape
and lowers the learning rate; it never starts a fresh optimizer).
:meth:`Fitter.step` makes one optimisation step; :meth:`Fitter.run` steps
until every stage has converged (or was cancelled) and calls
``callback(ProgressEvent)`` every ``every_n`` steps. The result is the best
iterate of the last stage by its weights (full penetration weight) and its
deepest overlap outside contact (:meth:`FitConfig.best_key`), so no
result depends on where a step cap cut an oscillation. :meth:`cancel`
and :meth:`restart` may be called from another thread; they take effect
before the next step. The fitter knows nothing of widgets, threads or the
store.
"""

from __future__ import annotations

import contextlib
import dataclasses
import threading
import time
from typing import Callable, Sequence

import numpy as np
import torch

from contactlab.body.keypoints import layout_names
from contactlab.body.params import FIELDS, BodyParams
from contactlab.fit import terms
from contactlab.fit.config import FitConfig, StageConfig
from contactlab.fit.init import initial_params
from contactlab.fit.init import to_body25
from contactlab.fit.priors import PosePrior, natural_pose, shape_prior, upright_loss
from contactlab.fit.problem import FitProblem


@dataclasses.dataclass
class ProgressEvent:
    """What a fit reports while it runs.

    Attributes:
        iteration: steps made so far (over all stages).
        stage: name of the current stage.
        losses: each active term's unweighted value, plus ``"total"`` (weighted sum).
        vertices: (P, V, 3) float32 vertices at this step (camera frame; P = 2 for a pair).
        params: the parameters at this step (detached copy).
        done: True on the last event of a run.
        reason: why the run ended (``converged``, ``max_steps``, ``cancelled``,
            ``diverged``), empty while running.
        persons: which persons of the fitted problem ``vertices`` holds, in
            order (None: all of them); :func:`fit_from_best_start` fits the
            groups of an image's persons one by one.
        start: which of the group's starts the event is of (index into the
            starts tried, :func:`advance_together`; None: a lone fit).
    """

    iteration: int
    stage: str
    losses: dict[str, float]
    vertices: np.ndarray
    params: BodyParams
    done: bool = False
    reason: str = ""
    persons: tuple[int, ...] | None = None
    start: int | None = None


@dataclasses.dataclass
class FitResult:
    """A finished (or stopped) fit: parameters, loss history and quick metrics."""

    params: BodyParams
    history: list[dict[str, float]]
    metrics: dict
    iterations: int
    reason: str
    seconds: float


ProgressCallback = Callable[[ProgressEvent], None]


class Fitter:
    """Fit two bodies of ``model`` to a :class:`FitProblem` (see module docstring)."""

    def __init__(
        self,
        model,
        problem: FitProblem,
        config: FitConfig | None = None,
        *,
        region_vertices: Sequence[np.ndarray] | None = None,
        proxy=None,
        extra_terms: dict[str, tuple[float, Callable[[torch.Tensor, BodyParams], torch.Tensor]]] | None = None,
    ) -> None:
        # extra_terms: name -> (weight in every stage, term(vertices, params)), e.g. fit.temporal's smoothness
        self.extra_terms = dict(extra_terms or {})
        self.model = model
        self.config = config or FitConfig()
        self._region_vertices = region_vertices
        self._proxy = proxy
        self._faces = torch.as_tensor(model.faces, device=model.device)
        self._pose_prior = PosePrior(model.pose_joint_names, model.device, model.dtype)
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self._pending: FitProblem | None = None
        self._start_time = time.monotonic()
        self._reset(problem, warm=None)

    # -- public ----------------------------------------------------------
    @property
    def done(self) -> bool:
        return self._reason != ""

    @property
    def params(self) -> BodyParams:
        """The current parameters; once done, the best iterate of the last stage."""
        if self.done and self._best is not None:
            return self._best[1]
        return self._current_params().detach()

    @property
    def final_criterion(self) -> float:
        """The criterion of the best iterate of the last stage (inf before it has one)."""
        return self._best[0] if self._best is not None else np.inf

    def lowest_criterion(self, since: int = 0) -> float:
        """The lowest criterion of the steps made after the first ``since`` (of all steps when none is)."""
        values = [h["criterion"] for h in self.history[since:]] or [h["criterion"] for h in self.history]
        return float(np.min(values)) if values else np.inf

    def cancel(self) -> None:
        """Stop the running fit before its next step (thread-safe)."""
        self._cancel.set()

    def restart(self, problem: FitProblem) -> None:
        """Start over on ``problem`` (new correspondences...), warm-started from the
        current parameters unless the problem has its own ``init_params``.
        Thread-safe: a running :meth:`run` picks it up before its next step.
        """
        checked = problem.checked(self._num_regions_for(problem), len(self.model.faces))
        with self._lock:
            self._pending = checked
        self._cancel.clear()

    def step(self) -> ProgressEvent | None:
        """One optimisation step; None when the fit has already finished."""
        if not self._begin_step():
            return None
        params = self._current_params()
        vertices = self.model.forward(params).vertices
        losses, total = self.step_losses(vertices, params)
        if self.done:  # diverged
            return self._event(vertices, losses, params)
        total.backward()
        return self._finish_step(vertices, params, losses)

    def _begin_step(self) -> bool:
        """Take a pending restart or cancel; True when a step is to be made."""
        self._apply_pending()
        if self._cancel.is_set():
            self._reason = "cancelled"
        if self.done:
            return False
        self._optimizer.zero_grad(set_to_none=True)
        return True

    def step_losses(self, vertices: torch.Tensor, params: BodyParams) -> tuple[dict[str, float], torch.Tensor]:
        """This step's losses and total of ``vertices`` (of ``params``) at the fitter's current stage; a total
        that is not finite ends the fit. Public for callers that pose several fitters' bodies in one batch
        (:func:`step_together`, ``fit.temporal.refine_span``)."""
        losses, total = self._losses(vertices, params, self.config.stages[self._stage_index])
        if not torch.isfinite(total):
            self._reason = "diverged"
        return losses, total

    def _finish_step(self, vertices: torch.Tensor, params: BodyParams, losses: dict[str, float]) -> ProgressEvent:
        """After the backward of this step's total: best iterate, Adam step, stage bookkeeping, the event."""
        snapshot = params.detach()  # the parameters these vertices and losses belong to
        ramp_done = self._penetration_ramp() >= 1.0 and self._prior_ramp() <= 1.0
        if ramp_done:
            self._keep_best(snapshot, losses)
        self._set_learning_rates(self.config.stages[self._stage_index])  # the stage's decay at this step
        self._optimizer.step()
        self._project_shape()
        self.iteration += 1
        self._stage_steps += 1
        self.history.append({"iteration": self.iteration, "stage": self._stage_index, **losses})
        self._advance_stage(losses["criterion"] if ramp_done else losses["total"])
        if self.done:
            return self._final_event()  # the best iterate, not the last step
        return self._event(vertices, losses, snapshot)

    def run(self, callback: ProgressCallback | None = None, every_n: int = 1, min_interval: float = 0.0) -> FitResult:
        """Step until done, calling ``callback`` on the first step, then every
        ``every_n`` steps (and no more often than ``min_interval`` seconds), and
        on the last step."""
        with self._threads():
            self._run(callback, every_n, min_interval)
        return self.result()

    def advance(self, until: int | None = None, callback: ProgressCallback | None = None) -> bool:
        """Step until ``until`` steps are made (None: until done), with ``callback`` as :meth:`run`
        (every step); True when done. :meth:`run` afterwards goes on from there (the same fit as one
        run); unlike :meth:`run` it computes no :class:`FitResult`.
        """
        with self._threads():
            self._run(callback, 1, 0.0, until)
        return self.done

    def optimizer_state(self) -> dict:
        """The Adam optimizer's state (moments and step count per parameter), to go on in another fit."""
        return self._optimizer.state_dict()

    def load_optimizer_state(self, state: dict) -> None:
        """Go on with ``state`` (from :meth:`optimizer_state`) before the first step, at this fit's own
        learning rates (loading a state also restores the learning rates it was saved with)."""
        self._optimizer.load_state_dict(state)
        self._set_learning_rates(self.config.stages[self._stage_index])

    @contextlib.contextmanager
    def _threads(self):
        saved_threads = torch.get_num_threads()
        if self.config.threads is not None:
            torch.set_num_threads(self.config.threads)
        try:
            yield
        finally:
            torch.set_num_threads(saved_threads)

    def _run(self, callback: ProgressCallback | None, every_n: int, min_interval: float, until: int | None = None) -> None:
        last_emit = -np.inf
        last_event = None
        steps_here = 0
        while until is None or self.iteration < until:
            event = self.step()
            if event is None:
                break
            last_event = event
            steps_here += 1
            now = time.monotonic()
            due = steps_here == 1 or (steps_here % max(1, every_n) == 0 and now - last_emit >= min_interval)
            if callback is not None and (due or event.done):
                callback(event)
                last_emit = now
            if event.done:
                break
        if callback is not None and last_event is not None and not last_event.done and until is None:
            callback(self._final_event())

    def result(self) -> FitResult:
        from contactlab.fit.metrics import fit_summary

        params = self.params
        posed = getattr(self, "_posed", None)  # chosen_start's bodies of these very parameters: pose once
        if posed is not None and posed[0] is params:
            vertices = posed[1]
        else:
            with torch.no_grad():
                vertices = self.model.forward(params).vertices
        metrics = fit_summary(self.model, vertices, self.problem, self._region_vertices_or_none())
        return FitResult(params, list(self.history), metrics, self.iteration, self._reason or "running",
                         time.monotonic() - self._start_time)

    # -- setup -----------------------------------------------------------
    def _num_regions_for(self, problem: FitProblem) -> int:
        if len(problem.region_pairs) == 0:
            return 1 << 30
        return len(self._regions())

    def _regions(self) -> Sequence[np.ndarray]:
        if self._region_vertices is None:
            self._region_vertices = model_regions(self.model)
        return self._region_vertices

    def _region_vertices_or_none(self) -> Sequence[np.ndarray] | None:
        return self._region_vertices if len(self.problem.region_pairs) else None

    def _proxy_mesh(self):
        if self._proxy is None:
            from contactlab.body.proxy import load_proxy

            self._proxy = load_proxy(self.model)
        return self._proxy

    def _reset(self, problem: FitProblem, warm: BodyParams | None) -> None:
        problem = problem.checked(self._num_regions_for(problem), len(self.model.faces))
        self.problem = problem
        torch.manual_seed(problem.seed)
        start = problem.init_params or warm
        self._cold = start is None  # a start from the keypoints alone (the pose prior's ramp runs only then)
        if start is None:
            start = initial_params(self.model, list(problem.keypoints), problem.layouts, problem.camera,
                                   tuple(problem.flip_facing), tuple(map(tuple, problem.depth_order)),
                                   problem.limb_start)
        start = start.to(device=self.model.device, dtype=self.model.dtype).detach()
        self._init_pose = start.body_pose.clone()
        self._tensors = {name: getattr(start, name).clone().requires_grad_(True) for name in FIELDS}
        self._template = start
        self._prepare_targets(problem)
        self.iteration = 0
        self.history: list[dict[str, float]] = []
        self._reason = ""
        self._last_losses: dict[str, float] = {}
        self._best: tuple[float, BodyParams, float] | None = None  # criterion, parameters, key (FitConfig.best_key)
        self._optimizer = torch.optim.Adam([{"params": [self._tensors[n]], "name": n, "lr": 0.0} for n in FIELDS])
        self._enter_stage(0)

    def _prepare_targets(self, problem: FitProblem) -> None:
        kw = dict(device=self.model.device, dtype=self.model.dtype)
        self._targets = [torch.as_tensor(k, **kw) for k in problem.keypoints]
        self._box_sizes = torch.stack([_box_size(t) for t in self._targets])
        self._region_pairs = torch.as_tensor(problem.region_pairs, dtype=torch.long)
        self._facet_pairs = torch.as_tensor(problem.facet_pairs, dtype=torch.long)
        self._region_people = torch.as_tensor(problem.region_people, dtype=torch.long)
        self._facet_people = torch.as_tensor(problem.facet_people, dtype=torch.long)
        self._sets = self._region_contact = None
        if len(problem.region_pairs) and self.config.contact_regions == "full":
            self._region_contact = terms.RegionContact(self._regions(), problem.region_pairs, problem.region_people,
                                                       self.config.contact_candidates, self.config.contact_refresh)
        elif len(problem.region_pairs):
            self._sets = terms.RegionSets(self._regions(), self.config.region_subset, problem.seed)
        self._prepare_priors(problem, kw)
        self._contact_limbs = torch.as_tensor(self._contact_limb_table(problem), **kw)
        self._overlap = None
        self._ground = None
        if problem.ground is not None:
            self._ground = (torch.as_tensor(problem.ground.normal, **kw), float(problem.ground.offset))

    def _contact_limb_table(self, problem: FitProblem) -> np.ndarray:
        """(P, K) 1 where a person's limb keypoint is near their annotated contact (FitConfig.contact_limb_radius)."""
        layouts = problem.layouts
        table = np.zeros((len(layouts), max(len(layout_names(layout)) for layout in layouts)))
        ids: list[list[np.ndarray]] = [[] for _ in layouts]
        if len(problem.region_pairs):
            regions = self._regions()
            for pair, people in zip(problem.region_pairs, problem.region_people):
                for region, person in zip(pair, people):
                    ids[int(person)].append(np.asarray(regions[int(region)], dtype=np.int64))
        faces = np.asarray(self.model.faces)
        for pair, people in zip(problem.facet_pairs, problem.facet_people):
            for face, person in zip(pair, people):
                ids[int(person)].append(faces[int(face)])
        if not any(ids):
            return table
        rest = self.model.neutral_vertices()
        with torch.no_grad():
            rest_t = torch.as_tensor(rest, device=self.model.device, dtype=self.model.dtype)[None]
            for p, layout in enumerate(layouts):
                if ids[p]:
                    names = layout_names(layout)
                    keypoints = self.model.keypoints(rest_t, layout)[0].cpu().numpy()
                    near = terms.keypoints_near(keypoints, names, rest, np.concatenate(ids[p]),
                                                self.config.contact_limb_radius)
                    table[p, :len(names)] = near
        return table

    def _prepare_priors(self, problem: FitProblem, kw: dict) -> None:
        """Natural-pose targets and extra pull for bones without keypoints; upright torsos without hips."""
        evidence, targets, hipless = [], [], []
        for keypoints, layout in zip(problem.keypoints, problem.layouts):
            kp25 = to_body25(np.asarray(keypoints), layout)
            e, t = natural_pose(self.model.pose_joint_names, kp25)
            evidence.append(e)
            targets.append(t)
            hipless.append(kp25[8, 2] < 0.3 and kp25[9, 2] < 0.3 and kp25[12, 2] < 0.3)
        self._natural_target = torch.as_tensor(np.stack(targets), **kw)
        self._natural_extra = torch.as_tensor(self.config.evidence_pull * (1.0 - np.stack(evidence)), **kw)
        self._hipless = torch.as_tensor(hipless, dtype=torch.bool)

    def _enter_stage(self, index: int) -> None:
        """Next stage: other parameters and learning rate, same optimizer (its moments carry over)."""
        self._stage_index = index
        self._stage_steps = 0
        self._stage_losses: list[float] = []
        stage = self.config.stages[index]
        self._weights = self.config.stage_weights(stage, self.problem.weights)
        self._final_weights = self.config.stage_weights(self.config.stages[-1], self.problem.weights)
        extra = {name: weight for name, (weight, _) in self.extra_terms.items()}
        self._weights, self._final_weights = self._weights | extra, self._final_weights | extra
        for name, tensor in self._tensors.items():
            tensor.requires_grad_(name in stage.params)
        self._set_learning_rates(stage)
        if index > 0:
            self._init_pose = self._tensors["body_pose"].detach().clone()  # stage 2 keeps the pose stage 1 found

    def _set_learning_rates(self, stage) -> None:
        for group in self._optimizer.param_groups:
            group["lr"] = stage.lr_at(self._stage_steps, group["name"]) if group["name"] in stage.params else 0.0

    def _apply_pending(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None:
            self._reset(pending, warm=self.params)

    # -- one step --------------------------------------------------------
    def _current_params(self) -> BodyParams:
        return self._template.replace(**self._tensors)

    def _losses(self, vertices: torch.Tensor, params: BodyParams, stage: StageConfig) -> tuple[dict[str, float], torch.Tensor]:
        values = self._term_values(vertices, params)
        ramps = {"penetration": self._penetration_ramp(), "pose_prior": self._prior_ramp()}
        total = sum(self._weights[name] * value * ramps.get(name, 1.0) for name, value in values.items())
        losses = {name: float(value.detach()) for name, value in values.items()}
        losses["total"] = float(total.detach())
        # the criterion of the best iterate, of convergence and of the choice of start: the final weights
        losses["criterion"] = float(sum(self._final_weights.get(n, 0.0) * v for n, v in losses.items() if n in values))
        if self._overlap_count is not None:
            losses["overlap_vertices"] = float(self._overlap_count)
        for name in ("contact_max", "deepest_outside"):
            if name in self._extras:
                losses[name] = self._extras[name]
        return losses, total

    def _penetration_ramp(self) -> float:
        """Multiplier of the penetration weight: grows geometrically from ``penetration_start`` to 1."""
        cfg = self.config
        if cfg.penetration_ramp <= 0 or self.iteration >= cfg.penetration_ramp:
            return 1.0
        return float(cfg.penetration_start ** (1.0 - self.iteration / cfg.penetration_ramp))

    def _prior_ramp(self) -> float:
        """Multiplier of the pose-prior weight: falls geometrically from ``pose_prior_start`` to 1 on a cold
        start; 1 on a warm one (a fitted pose is not pulled back to rest by a re-fit)."""
        cfg = self.config
        steps = min(cfg.pose_prior_ramp, cfg.stages[0].max_steps)  # within the first stage, however short
        if not self._cold or steps <= 0 or self.iteration >= steps:
            return 1.0
        return float(cfg.pose_prior_start ** (1.0 - self.iteration / steps))

    def _keep_best(self, params: BodyParams, losses: dict[str, float]) -> None:
        """Remember the best iterate of the last stage by the final weights and the deepest overlap (best_key)."""
        if self._stage_index != len(self.config.stages) - 1:
            return
        key = self.config.best_key(losses["criterion"], losses.get("deepest_outside", 0.0))
        if self._best is None or key < self._best[2]:
            self._best = (losses["criterion"], params, key)

    def _term_values(self, vertices: torch.Tensor, params: BodyParams) -> dict[str, torch.Tensor]:
        w, cfg, values = self._weights, self.config, {}
        self._overlap_count, self._extras = None, {}
        if w.get("keypoints"):
            values["keypoints"] = self._keypoint_term(vertices)
        if w.get("pose_prior"):
            values["pose_prior"] = self._pose_prior(params.body_pose, self._natural_target, self._natural_extra)
        if w.get("upright") and bool(self._hipless.any()):
            values["upright"] = upright_loss(params.global_orient, self._hipless)
        if w.get("init_pose"):
            values["init_pose"] = ((params.body_pose - self._init_pose) ** 2).sum((-1, -2)).mean()
        if w.get("shape"):
            values["shape"] = shape_prior(params.shape)
        if w.get("contact") and (self._sets is not None or self._region_contact is not None):
            distances = self._contact_distances(vertices)
            values["contact"] = terms.hinge(distances, cfg.contact_tolerance).sum()  # summed: every contact pulls fully
            self._extras["contact_max"] = float(distances.detach().max())
        if w.get("facets") and len(self._facet_pairs):
            distances = terms.people_facet_distances(vertices, self._faces, self._facet_people, self._facet_pairs)
            values["facets"] = terms.hinge(distances, cfg.facet_tolerance).sum()
        if w.get("penetration") and cfg.penetration_test == "normals":
            overlap = self._surface_overlap()
            excess, self._overlap_count = overlap(vertices)
            values["penetration"] = excess / cfg.penetration_unit
            self._extras["deepest_outside"] = overlap.deepest_outside
        elif w.get("penetration"):
            proxy = self._proxy_mesh()
            posed = proxy.posed(vertices)
            winding = None
            if cfg.penetration_test == "winding":
                from contactlab.body.proxy import inside as winding
            values["penetration"] = sum(terms.penetration_loss(posed[a], posed[b], proxy.faces_tensor(vertices.device),
                                                                cfg.penetration_radius, winding)[0]
                                        for a, b in self.problem.person_pairs()) / cfg.penetration_unit
        if w.get("ground") and self._ground is not None:
            values["ground"] = terms.ground_loss(vertices, *self._ground)
        for name, (_, term) in self.extra_terms.items():
            values[name] = term(vertices, params)
        return values

    def _contact_distances(self, vertices: torch.Tensor) -> torch.Tensor:
        """(N,) distance of each annotated region pair (FitConfig.contact_regions)."""
        if self._region_contact is not None:
            return self._region_contact(vertices)
        return terms.people_region_distances(vertices, self._region_people, self._region_pairs, self._sets)

    def _surface_overlap(self) -> terms.SurfaceOverlap:
        if self._overlap is None:
            cfg, problem = self.config, self.problem
            allowed: dict[tuple[int, int], np.ndarray] = {}
            if len(problem.region_pairs):
                owner = self._vertex_region()
                for (ra, rb), (pa, pb) in zip(problem.region_pairs, problem.region_people):
                    for person, other, region in ((pa, pb, ra), (pb, pa, rb)):
                        mask = allowed.setdefault((int(person), int(other)), np.zeros(len(owner), dtype=bool))
                        mask |= owner == region
            self._overlap = terms.SurfaceOverlap(problem.person_pairs(), allowed, self._faces, cfg.penetration_radius,
                                                 cfg.contact_allowance, cfg.clearance, cfg.penetration_refresh,
                                                 cfg.penetration_soft)
        return self._overlap

    def _vertex_region(self) -> np.ndarray:
        owner = np.full(self.model.num_vertices, -1)
        for r, idx in enumerate(self._regions()):
            owner[np.asarray(idx, dtype=np.int64)] = r
        return owner

    def _keypoint_term(self, vertices: torch.Tensor) -> torch.Tensor:
        camera, cfg = self.problem.camera, self.config
        stage = self.config.stages[self._stage_index]
        sigma = stage.keypoint_sigma or cfg.keypoint_sigma
        layouts = self.problem.layouts
        groups: dict[str, list[int]] = {}
        for p, layout in enumerate(layouts):
            groups.setdefault(layout, []).append(p)
        loss = vertices.new_zeros(())
        for layout, people in groups.items():
            projected = camera.project(self.model.keypoints(vertices[people], layout))
            target = torch.stack([self._targets[p] for p in people])
            scale = None
            if stage.contact_limb_keypoints != 1.0:
                scale = 1.0 + (stage.contact_limb_keypoints - 1.0) * self._contact_limbs[people, :target.shape[1]]
            loss = loss + len(people) * terms.keypoint_loss(projected, target, self._box_sizes[people],
                                                            cfg.box_pixels, sigma, scale)
        return loss  # summed over people: a person's keypoints weigh the same in a pair and in a crowded image

    def _project_shape(self) -> None:
        with torch.no_grad():
            self._tensors["shape"].clamp_(0.0, 1.0)

    def _advance_stage(self, total: float) -> None:
        stage = self.config.stages[self._stage_index]
        self._stage_losses.append(total)
        converged = self._stage_steps >= stage.min_steps and _flat(self._stage_losses, self.config.window, self.config.rel_tol)
        if not converged and self._stage_steps < stage.max_steps:
            return
        if self._stage_index + 1 < len(self.config.stages):
            self._enter_stage(self._stage_index + 1)
        else:
            self._reason = "converged" if converged else "max_steps"
            self._restore_best()

    def _restore_best(self) -> None:
        """Set the parameters to the best iterate (what :attr:`params` and the last event report)."""
        if self._best is None:
            return
        with torch.no_grad():
            for name in FIELDS:
                self._tensors[name].copy_(getattr(self._best[1], name))

    def _event(self, vertices: torch.Tensor, losses: dict[str, float], params: BodyParams) -> ProgressEvent:
        self._last_losses = losses
        return ProgressEvent(
            iteration=self.iteration,
            stage=self.config.stages[self._stage_index].name,
            losses=losses,
            vertices=vertices.detach().cpu().numpy().astype(np.float32),
            params=params if not params.transl.requires_grad else params.detach(),
            done=self.done,
            reason=self._reason,
        )

    def _final_event(self) -> ProgressEvent:
        params = self.params
        with torch.no_grad():
            vertices = self.model.forward(params).vertices
        return self._event(vertices, self._last_losses, params)


def model_regions(model) -> list[np.ndarray]:
    """The vertex ids of each contact region of ``model``'s region scheme."""
    from contactlab.annotate.regions import NUM_REGIONS, load_region_scheme

    scheme = load_region_scheme(model.name)
    return [np.asarray(scheme.region_vertices(r)) for r in range(NUM_REGIONS)]


def _box_size(keypoints: torch.Tensor) -> torch.Tensor:
    """Larger side of the box of a person's confident keypoints (at least 32 px)."""
    visible = keypoints[keypoints[:, 2] > 0, :2]
    extent = (visible.amax(0) - visible.amin(0)).max()
    return extent.clamp_min(32.0)


def _flat(losses: list[float], window: int, rel_tol: float) -> bool:
    """True when a line fitted to the last ``window`` losses is nearly flat (relative)."""
    if len(losses) < window:
        return False
    recent = np.asarray(losses[-window:])
    slope = np.polyfit(np.arange(window), recent, 1)[0]
    return abs(slope) * window <= rel_tol * max(abs(recent.mean()), 1e-8)


@dataclasses.dataclass(frozen=True)
class StartPruning:
    """When the starts of a group are compared before their end, and how far apart they must be.

    Every start makes ``after`` steps; its score is its lowest criterion from
    step ``since`` on (the penetration ramp is over: the criterion is the
    final one); a start scoring above ``(1 + margin)`` x the best score
    stops there, the others run to their end and :func:`chosen_start` chooses
    among them. Measured on the real sample (both keypoint sets,
    clean and 3 noise seeds, 40 groups, docs/fitting.md "Speed"): at step 80
    the start that ends lowest scored at most 1.35 x the best, so 0.5 keeps
    it with room; at step 60 it scored up to 1.9 x.
    """

    after: int = 80
    since: int = 40
    margin: float = 0.5
    # A second look at step ``again`` (None: none), the same score against ``again_margin``: the starts
    # still far behind then stop too (docs/fitting.md, eighth pass (starts)).
    again: int | None = None
    again_margin: float = 0.3
    # At step ``twins`` (None: never) of two starts differing only in their limbs (FitConfig.limb_starts) the one
    # of higher score stops: with it the limb starts cost 10-15 % more CPU, not 80 % (docs/fitting.md, ninth pass).
    twins: int | None = 40


PRUNING = StartPruning()


def fit_from_best_start(model, problem: FitProblem, config: FitConfig | None = None, *, trial_steps: int | None = None,
                        region_vertices=None, callback: ProgressCallback | None = None,
                        pruning: StartPruning | None = PRUNING) -> FitResult:
    """Fit ``problem``, trying the plausible starts where the keypoints leave depth order or facing open.

    The persons fall into groups linked by correspondences (:func:`person_groups`);
    groups share no term, so each is fitted on its own, with its own starts
    and its own best iterate (one group's minimum never decides another's).
    Without a warm start or the annotator's hints, every pair of persons of a
    group is tried with either in front, and each person of
    :func:`ambiguous_facing` turned round (identical starts once). Every start
    runs to the end and :func:`chosen_start` chooses among them (the most
    annotated contacts met among those within a margin of the lowest final
    criterion, :mod:`contactlab.fit.starts`): a short trial did not predict which minimum a start reaches (docs/fitting.md); only a
    start already far behind the best after ``pruning.after`` steps stops
    there (:class:`StartPruning`; None runs every start to its end). The
    starts of a group step as one batch (:func:`advance_together`). With
    ``trial_steps`` the starts run that many steps and only the best goes on
    (cheaper, the former behaviour). ``callback`` gets the progress of every
    start of every group (each event's ``persons`` says whose bodies it holds);
    raising from it stops the fit.
    """
    started = time.monotonic()
    if region_vertices is None and len(problem.region_pairs):
        region_vertices = model_regions(model)
    groups = person_groups(problem)
    if len(groups) == 1:
        result = _fit_group(model, problem, config, trial_steps, region_vertices, callback, pruning)
    else:
        parts = [(group, _fit_group(model, group_problem(problem, group), config, trial_steps, region_vertices,
                                    _tagged(callback, group), pruning)) for group in groups]
        result = _merged(model, problem, parts, region_vertices)
    result.seconds = time.monotonic() - started  # every start and group included
    return result


def _fit_group(model, problem: FitProblem, config, trial_steps, region_vertices, callback,
               pruning: StartPruning | None = None) -> FitResult:
    """The best of the plausible starts of one group of persons (see :func:`fit_from_best_start`)."""
    fitters = group_starts(model, problem, config, region_vertices)
    if len(fitters) == 1:
        return fitters[0].run(callback)
    if trial_steps:
        advance_together(fitters, trial_steps)
        fitters = [min(fitters, key=lambda f: f.history[-1]["criterion"] if f.history else np.inf)]
    elif pruning is not None:
        fitters = _pruned(fitters, pruning, callback)
    advance_together(fitters, None, callback)
    return chosen_start(model, fitters).result()  # the metrics of the kept start only


def group_starts(model, problem: FitProblem, config: FitConfig | None, region_vertices=None) -> list["Fitter"]:
    """A fitter for each of the group's :func:`plausible_starts` with the limbs at rest; for a group of two
    persons without ``init_params`` (with ``FitConfig.limb_starts``) also each depth-order start with the
    limbs along their keypoints (``FitProblem.limb_start``; a larger group already has up to
    :data:`MAX_STARTS` starts, and twins of its batch cost the most). A start identical to one listed: once."""
    starts = plausible_starts(model, problem)
    variants = [(flip, order, False) for flip, order in starts]
    if (config or FitConfig()).limb_starts and problem.init_params is None and problem.num_people == 2:
        variants += [(flip, order, True) for flip, order in starts if not flip]
    fitters: list[Fitter] = []
    for flip, order, limb_start in variants:
        fitter = Fitter(model, dataclasses.replace(problem, flip_facing=flip, depth_order=order,
                                                   limb_start=limb_start), config, region_vertices=region_vertices)
        region_vertices = fitter._region_vertices
        if not any(_same_start(fitter, other) for other in fitters):
            fitters.append(fitter)
    return fitters


def chosen_start(model, fitters: Sequence["Fitter"]) -> "Fitter":
    """The finished start a group keeps: :func:`contactlab.fit.starts.choose_start` over their outcomes
    (annotated contacts met, overlap outside contact, then the final criterion)."""
    from contactlab.fit.starts import choose_start, start_quality

    if len(fitters) == 1:
        return fitters[0]
    qualities = []
    for fitter in fitters:
        with torch.no_grad():
            vertices = model.forward(fitter.params).vertices
        fitter._posed = (fitter.params, vertices)
        qualities.append(start_quality(model, fitter.problem, vertices, fitter._region_vertices_or_none()))
    return fitters[choose_start([f.final_criterion for f in fitters], qualities)]


def _pruned(fitters: list["Fitter"], pruning: StartPruning, callback: ProgressCallback | None) -> list["Fitter"]:
    """The starts still close to the best after ``pruning.after`` steps each (see :class:`StartPruning`);
    the others leave the batch."""
    if pruning.twins is not None and any(f.problem.limb_start for f in fitters):
        advance_together(fitters, pruning.twins, callback)
        fitters = _better_twins(fitters, pruning.since)
    looks = [(pruning.after, pruning.margin)] + ([(pruning.again, pruning.again_margin)] if pruning.again else [])
    for after, margin in looks:
        advance_together(fitters, after, callback)
        fitters = [fitters[n] for n in start_survivors([f.lowest_criterion(pruning.since) for f in fitters], margin)]
    return fitters


def _better_twins(fitters: list["Fitter"], since: int) -> list["Fitter"]:
    """Of the starts that differ only in their limbs (``FitProblem.limb_start``), the one scoring lower."""
    best: dict = {}
    for fitter in fitters:
        key = (tuple(fitter.problem.flip_facing), tuple(map(tuple, fitter.problem.depth_order)))
        if key not in best or fitter.lowest_criterion(since) < best[key].lowest_criterion(since):
            best[key] = fitter
    return [f for f in fitters if f in best.values()]


def advance_together(fitters: Sequence["Fitter"], until: int | None = None,
                     callback: ProgressCallback | None = None) -> None:
    """Step the fitters (the starts of one group) until each has made ``until`` steps or is done (None: done).

    Each step of all of them is one batched body forward and backward
    (:func:`step_together`); each keeps its own losses, Adam state, stages,
    convergence and best iterate, and leaves the batch when done. ``callback``
    gets each start's event of each step (``event.start``: its index in
    ``fitters``).
    """
    if not fitters:
        return
    index = {id(f): n for n, f in enumerate(fitters)}
    with fitters[0]._threads():
        while going := [f for f in fitters if not f.done and (until is None or f.iteration < until)]:
            for fitter, event in step_together(going):
                if callback is not None:
                    callback(dataclasses.replace(event, start=index[id(fitter)]))


def step_together(fitters: Sequence["Fitter"]) -> list[tuple["Fitter", ProgressEvent]]:
    """One step of each fitter not done, as :meth:`Fitter.step` makes it alone, in one body forward and one
    backward per kind of step (shape free or frozen: the frozen ones reuse Anny's cached rest model).

    Each fitter's total depends on its own parameters only, so the summed
    backward gives each the gradient of its own total (batched float order:
    not bit-for-bit the lone step's). Returns (fitter, event) in ``fitters``' order.
    """
    ready = [f for f in fitters if f._begin_step()]
    events: dict[int, ProgressEvent] = {}
    for batch in _same_kind_of_step(ready):
        params = [f._current_params() for f in batch]
        vertices = batch[0].model.forward(BodyParams.cat(params)).vertices
        stepped, totals = [], []
        for fitter, own, chunk in zip(batch, params, torch.split(vertices, [p.batch_size for p in params])):
            losses, total = fitter.step_losses(chunk, own)
            if fitter.done:  # diverged: no step
                events[id(fitter)] = fitter._event(chunk, losses, own)
            else:
                stepped.append((fitter, own, chunk, losses))
                totals.append(total)
        if totals:
            torch.stack(totals).sum().backward()
        for fitter, own, chunk, losses in stepped:
            events[id(fitter)] = fitter._finish_step(chunk, own, losses)
    return [(f, events[id(f)]) for f in fitters if id(f) in events]


def _same_kind_of_step(fitters: Sequence["Fitter"]) -> list[list["Fitter"]]:
    """The fitters split by model and by whether their shape moves this step (order kept)."""
    kinds: dict[tuple[int, bool], list[Fitter]] = {}
    for fitter in fitters:
        kinds.setdefault((id(fitter.model), fitter._tensors["shape"].requires_grad), []).append(fitter)
    return list(kinds.values())


def start_survivors(scores: Sequence[float], margin: float) -> list[int]:
    """Indices of the scores within ``(1 + margin)`` x the lowest (a score that is not finite counts as inf)."""
    scores = [float(s) if np.isfinite(s) else np.inf for s in scores]
    best = min(scores)
    if not np.isfinite(best):
        return list(range(len(scores)))
    return [n for n, score in enumerate(scores) if score <= best * (1.0 + margin)]


def _tagged(callback: ProgressCallback | None, persons: list[int]) -> ProgressCallback | None:
    """``callback`` for a group's fit: its events say which persons they hold."""
    if callback is None:
        return None
    return lambda event: callback(dataclasses.replace(event, persons=tuple(persons)))


def _same_start(a: "Fitter", b: "Fitter") -> bool:
    return all(torch.equal(getattr(a._template, name), getattr(b._template, name)) for name in FIELDS)


def person_groups(problem: FitProblem) -> list[list[int]]:
    """Persons linked (directly or through others) by correspondences, each group sorted.

    A person without correspondences joins the first group: every group
    needs two bodies, and such a person shares no term with anyone.
    """
    group = list(range(problem.num_people))

    def root(p: int) -> int:
        while group[p] != p:
            p = group[p]
        return p

    for a, b in problem.person_pairs():
        group[root(a)] = root(b)
    members: dict[int, list[int]] = {}
    for p in range(problem.num_people):
        members.setdefault(root(p), []).append(p)
    groups = sorted(members.values())
    lone = [g for g in groups if len(g) == 1]
    groups = [g for g in groups if len(g) > 1] or [[]]
    groups[0] = sorted(groups[0] + [p for g in lone for p in g])
    return groups


def group_problem(problem: FitProblem, persons: list[int]) -> FitProblem:
    """The sub-problem of ``persons`` (indices into ``problem``): their keypoints, correspondences, hints, start."""
    index = {p: n for n, p in enumerate(persons)}

    def rows(pairs, people):
        people = np.asarray(people if people is not None else [(0, 1)] * len(pairs), dtype=np.int64).reshape(-1, 2)
        keep = [n for n, (a, b) in enumerate(people) if int(a) in index and int(b) in index]
        return (np.asarray(pairs, dtype=np.int64).reshape(-1, 2)[keep],
                np.asarray([(index[int(a)], index[int(b)]) for a, b in people[keep]], dtype=np.int64).reshape(-1, 2))

    region_pairs, region_people = rows(problem.region_pairs, problem.region_people)
    facet_pairs, facet_people = rows(problem.facet_pairs, problem.facet_people)
    init = None if problem.init_params is None else problem.init_params.select(persons)
    return dataclasses.replace(
        problem, keypoints=[problem.keypoints[p] for p in persons], layout=[problem.layouts[p] for p in persons],
        region_pairs=region_pairs, region_people=region_people, facet_pairs=facet_pairs, facet_people=facet_people,
        init_params=init, flip_facing=tuple(index[p] for p in problem.flip_facing if p in index),
        depth_order=tuple((index[a], index[b]) for a, b in problem.depth_order if a in index and b in index))


def _merged(model, problem: FitProblem, parts: list[tuple[list[int], FitResult]], region_vertices) -> FitResult:
    """One result of the whole problem from its groups' results."""
    from contactlab.fit.metrics import fit_summary

    owner = {p: (n, k) for n, (group, _) in enumerate(parts) for k, p in enumerate(group)}
    params = BodyParams.cat([parts[n][1].params.select([k]) for n, k in (owner[p] for p in range(problem.num_people))])
    with torch.no_grad():
        vertices = model.forward(params).vertices
    regions = region_vertices if len(problem.region_pairs) else None
    reasons = [r.reason for _, r in parts]
    return FitResult(params, [h for _, r in parts for h in r.history], fit_summary(model, vertices, problem, regions),
                     max(r.iterations for _, r in parts), next((x for x in reasons if x != "converged"), "converged"), 0.0)


def plausible_starts(model, problem: FitProblem) -> list[tuple[tuple[int, ...], tuple[tuple[int, int], ...]]]:
    """(flip_facing, depth_order) of the starts worth trying (one: the problem's own)."""
    from contactlab.fit.init import ambiguous_facing

    own = (tuple(problem.flip_facing), tuple(map(tuple, problem.depth_order)))
    if problem.init_params is not None or problem.flip_facing or problem.depth_order:
        return [own]
    starts = []
    for a, b in problem.person_pairs():
        starts += [((), ((a, b),)), ((), ((b, a),))]
    for person in ambiguous_facing(model, list(problem.keypoints), problem.layouts, problem.camera):
        starts.append(((person,), ()))
    return starts[:MAX_STARTS] or [own]


MAX_STARTS = 4
