"""Term weights and the two-stage schedule of the fit.

Modelled on the published two-stage schedule (formats.md): stage 1 fits
translation, shape and pose with region contact; stage 2 fixes the shape and
anchors the pose to where stage 1 left it. Departures (measured on the real
FlickrCI3D sample, docs/fitting.md): interpenetration is on from the first
step, bounded (an excess depth summed per vertex, in units of
``penetration_unit`` vertices) and ramped up over ``penetration_ramp``
steps; one Adam optimizer runs through both stages (the stage change only
freezes the shape and lowers the learning rate); contact is measured on
the full regions (not 40-vertex subsets) and summed over the
correspondences beyond a 1.5 cm tolerance; limb keypoints near an annotated
contact weigh half; the fit returns its best iterate by the final weights.
Global orientation is optimised in both stages, learning rates are 0.03 /
0.01 instead of 0.01 / 0.001.
"""

from __future__ import annotations

import dataclasses
import math

TERMS = ("keypoints", "pose_prior", "init_pose", "shape", "contact", "facets", "penetration", "ground", "upright")


@dataclasses.dataclass
class StageConfig:
    """One stage: which parameters move, how fast, for how long, and term weights."""

    name: str
    params: tuple[str, ...]
    lr: float
    max_steps: int
    min_steps: int
    weights: dict[str, float]
    lr_final: float = 1.0  # the learning rate at the step cap, x lr: a cosine decay over the stage (1: constant)
    keypoint_sigma: float | None = None  # the stage's Geman-McClure scale (px); None: FitConfig.keypoint_sigma
    # x the keypoint weight for a person's limb keypoints near their annotated contact (FitConfig.contact_limb_radius)
    contact_limb_keypoints: float = 1.0
    lr_scale: dict[str, float] = dataclasses.field(default_factory=dict)  # parameter -> x lr (absent: 1)
    lr_warmup: int = 0  # steps over which the rate grows linearly from lr / warmup to lr (0: none)

    def lr_at(self, step: int, param: str | None = None) -> float:
        """The learning rate of the stage's ``step``-th step (0-based; a linear warm-up over ``lr_warmup``
        steps, then cosine from ``lr`` to ``lr_final`` x lr at the cap), x ``lr_scale[param]`` for one
        parameter's group."""
        scale = self.lr_scale.get(param, 1.0) if param is not None else 1.0
        if self.lr_warmup > 0:
            scale *= min(1.0, (step + 1) / self.lr_warmup)
        if self.lr_final == 1.0 or self.max_steps <= 0:
            return self.lr * scale
        done = min(step, self.max_steps) / self.max_steps
        return scale * self.lr * (self.lr_final + (1.0 - self.lr_final) * 0.5 * (1.0 + math.cos(math.pi * done)))


def default_stages() -> list[StageConfig]:
    return [
        StageConfig(
            "stage1", ("global_orient", "transl", "body_pose", "shape"), lr=0.03, max_steps=80, min_steps=40,
            weights={"keypoints": 1.0, "pose_prior": 0.002, "init_pose": 0.0, "shape": 0.01, "contact": 0.3,
                     "facets": 0.3, "penetration": 0.5, "ground": 1.0, "upright": 0.05},
            contact_limb_keypoints=0.5,
        ),
        StageConfig(
            "stage2", ("global_orient", "transl", "body_pose"), lr=0.02, max_steps=80, min_steps=30,
            weights={"keypoints": 1.0, "pose_prior": 0.002, "init_pose": 0.0005, "shape": 0.0, "contact": 0.3,
                     "facets": 0.3, "penetration": 0.5, "ground": 1.0, "upright": 0.05},
            contact_limb_keypoints=0.5,
        ),
    ]


@dataclasses.dataclass
class FitConfig:
    """Schedule and options of a fit.

    Attributes:
        stages: the stages, run in order.
        window: number of last losses the early-stop slope is fitted on.
        rel_tol: a stage stops when |slope| * window < rel_tol * mean loss.
        keypoint_sigma: Geman-McClure scale of the reprojection residual, in
            pixels of a person box rescaled to ``box_pixels``.
        box_pixels: the size keypoint residuals are rescaled to (published: 512).
        region_subset: vertices per region of the contact term's ``"subsets"`` (published: 40).
        contact_tolerance: a region pair closer than this (m) is not pulled
            (the term is sum(relu(d - tolerance))): at the synthetic truth the
            full regions are 0.1-1.3 cm apart where they touch (their
            40-vertex subsets 0.5-3 cm), and PCC is judged at 5 cm.
        facet_tolerance: the same for the clicked facets' centroids (0: off).
        contact_regions: ``"subsets"`` (the contact term measures each region
            pair on its ``region_subset`` vertices, as published code does) or
            ``"full"`` (on all the vertices of both regions, through the
            ``contact_candidates`` closest vertex pairs refreshed every
            ``contact_refresh`` steps: :class:`contactlab.fit.terms.RegionContact`).
        penetration: False turns the interpenetration term off in every stage.
        penetration_radius: only vertices of A closer than this (m) to a vertex of B
            are tested for being inside B.
        penetration_test: ``"normals"`` (full mesh: depth behind the nearest
            vertex's tangent plane, nearest vertices refreshed every
            ``penetration_refresh`` steps) or ``"winding"`` (the proxy's
            winding number, the former exact test, about 10x slower).
        penetration_unit: vertices whose summed excess depth weighs like one
            correspondence's gap (the term is sum(excess) / unit).
        penetration_soft: excess depths (m) below this cost quadratically
            (:func:`contactlab.fit.terms.soft_excess`; 0: linear, the default).
        penetration_ramp: steps over which the penetration weight grows
            from ``penetration_start`` x to its full value.
        pose_prior_start, pose_prior_ramp: on a cold start (no ``init_params``,
            no warm start) the pose prior's weight starts at ``pose_prior_start``
            x and falls geometrically to its value over ``pose_prior_ramp``
            steps (at most the first stage's; 0: off, the default), as SMPLify
            anneals its prior. 150x over 60 steps met every real target and
            took the synthetic PA-MPJPE from 52.1 to 48.0 mm, but moved the
            24-frame video fit's first frame to another minimum (PCC@5 90 %,
            docs/fitting.md, ninth pass).
        limb_starts: in a group of two persons, each depth-order start of
            ``fit.fitter.fit_from_best_start`` is tried twice, with the limbs
            at rest and along their keypoints (``FitProblem.limb_start``); the
            worse twin stops at ``StartPruning.twins``, then the choice of
            start decides (docs/fitting.md, ninth pass).
        contact_allowance: overlap (m) allowed without cost to the vertices of
            the annotated contact regions (soft tissue); elsewhere surfaces
            are kept ``clearance`` (m) apart.
        best_deep_knee, best_deep_scale: the best iterate of the last stage is
            the one of least :meth:`best_key`: its criterion, x (1 + the loss's
            deepest depth outside the annotated regions beyond the knee, per
            the scale): of two close iterates the one less deep is kept.
        contact_limb_radius: a person's limb keypoints (elbows, wrists, knees,
            ankles, feet) within this distance (m, on the rest mesh) of a vertex
            of their annotated contact regions or clicked facets are weighted
            by the stage's ``contact_limb_keypoints``: where keypoints and
            contact disagree (an occluded arm round the other), the contact
            keeps its say when the stage pulls the keypoints harder.
        evidence_pull: extra weight of the pull to a natural pose for bones
            whose keypoints are missing (x (1 - evidence)).
        threads: torch threads while :meth:`Fitter.run` runs (restored after);
            None leaves torch's setting. One thread is the default because a
            2-thread step was 5-10x slower than a 1-thread one whenever another
            process used a core (measured on the 2-core machine).
    """

    stages: list[StageConfig] = dataclasses.field(default_factory=default_stages)
    window: int = 20
    rel_tol: float = 2e-3
    keypoint_sigma: float = 100.0
    box_pixels: float = 512.0
    region_subset: int | None = 40
    contact_tolerance: float = 0.015
    facet_tolerance: float = 0.0
    contact_regions: str = "full"
    contact_candidates: int = 8
    contact_refresh: int = 4
    penetration: bool = True
    penetration_radius: float = 0.05
    penetration_test: str = "normals"
    penetration_unit: float = 25.0
    penetration_ramp: int = 40
    penetration_start: float = 0.3
    penetration_refresh: int = 8
    pose_prior_start: float = 150.0
    pose_prior_ramp: int = 0
    limb_starts: bool = True
    penetration_soft: float = 0.0
    contact_allowance: float = 0.01
    clearance: float = 0.002
    evidence_pull: float = 30.0
    contact_limb_radius: float = 0.1
    best_tolerance: float = 1e-3
    best_deep_knee: float = 0.006
    best_deep_scale: float = 0.01
    threads: int | None = 1

    CHOICES = {"contact_regions": ("full", "subsets"), "penetration_test": ("normals", "winding")}

    def __post_init__(self) -> None:
        for name, allowed in self.CHOICES.items():
            if getattr(self, name) not in allowed:
                from contactlab.errors import ContactLabError

                raise ContactLabError(f"{name} {getattr(self, name)!r} is not one of {', '.join(allowed)}", field=name)

    def best_key(self, criterion: float, deepest_outside: float) -> float:
        """What the best iterate of the last stage minimises: the criterion, x (1 + the loss's deepest depth
        outside the annotated regions beyond ``best_deep_knee``, per ``best_deep_scale``)."""
        return criterion * (1.0 + max(0.0, deepest_outside - self.best_deep_knee) / self.best_deep_scale)

    def stage_weights(self, stage: StageConfig, overrides: dict[str, float]) -> dict[str, float]:
        """The stage's weights with ``{"term": w}`` and ``{"stageN.term": w}`` overrides applied."""
        weights = dict(stage.weights)
        for key, value in overrides.items():
            scope, _, term = key.rpartition(".")
            if term not in TERMS:
                from contactlab.errors import ContactLabError

                raise ContactLabError(f"unknown term {term!r} (known: {', '.join(TERMS)})", field="weights")
            if scope in ("", stage.name):
                weights[term] = float(value)
        if not self.penetration:
            weights["penetration"] = 0.0
        return weights
