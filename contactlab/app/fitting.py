"""The window's fitting: Refit, Live re-fitting, cancel, keep and revert.

:class:`FitCoordinator` builds a fit problem from the store (the same job the
``contactlab fit`` command runs), hands it to :class:`~contactlab.app.live_fit.LiveFit`,
moves the scene view's meshes and the image overlay as progress arrives, and
offers the finished fit to the controller, where keeping or reverting it is
one undoable step. With Live on, every change of the open pair's
correspondences restarts the fit.
"""

from __future__ import annotations

import time

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtWidgets import (
    QCheckBox, QGroupBox, QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget,
)

from contactlab.app.live_fit import FitCandidate, FitProgress, LiveFit
from contactlab.app.loss_plot import LossPlot
from contactlab.errors import ContactLabError


class FitPanel(QGroupBox):
    """Fit buttons, a status line and the loss plot; the window's actions drive it."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Fit", parent)
        self.refit, self.cancel = QPushButton("Refit"), QPushButton("Cancel")
        self.keep, self.revert = QPushButton("Keep"), QPushButton("Revert")
        self.live = QCheckBox("Live")
        self.live.setToolTip("Re-fit after every change of the correspondences")
        self.status = QLabel("no fit running")
        self.status.setWordWrap(True)
        self.plot = LossPlot()
        layout = QVBoxLayout(self)
        for widgets in ((self.live, self.refit, self.cancel), (self.keep, self.revert)):
            row = QHBoxLayout()
            for widget in widgets:
                row.addWidget(widget)
            layout.addLayout(row)
        layout.addWidget(self.status)
        layout.addWidget(self.plot, 1)
        self.set_buttons(running=False, candidate=False)

    def set_buttons(self, running: bool, candidate: bool) -> None:
        self.cancel.setEnabled(running)
        self.keep.setEnabled(candidate and not running)
        self.revert.setEnabled(candidate and not running)


def summary_line(metrics: dict) -> str:
    """One line of a fit's headline metrics for the status line."""
    parts = []
    distances = metrics.get("region_distances_m") or []
    if distances:
        parts.append(f"contact residual {1000 * float(np.mean(distances)):.0f} mm")
    reprojection = metrics.get("reprojection_px") or []
    if reprojection:
        parts.append(f"reprojection {np.nanmean(reprojection):.1f} px")
    inter = metrics.get("interpenetration") or {}
    if inter:
        parts.append(f"{inter.get('inside_vertices', 0)} vertices inside, {1000 * inter.get('deepest_m', 0):.0f} mm deep")
    return ", ".join(parts)


class FitCoordinator(QObject):
    """See the module docstring. ``updated`` fires after each drawn step (benchmarks)."""

    updated = Signal(int)  # iteration drawn

    def __init__(self, window, panel: FitPanel) -> None:
        super().__init__(window)
        self.window, self.panel = window, panel
        self.live_fit: LiveFit | None = None
        self.live = False
        self.updates = 0
        self.first_update_latency: float | None = None
        self._seen: tuple | None = None
        self._running_pair: int | None = None
        self._proxy_faces: np.ndarray | None = None
        controller = window.controller
        controller.changed.connect(self._annotation_changed)
        controller.fit_changed.connect(self._fit_changed)
        panel.refit.clicked.connect(self.refit)
        panel.cancel.clicked.connect(self.cancel)
        panel.keep.clicked.connect(self.keep)
        panel.revert.clicked.connect(self.revert)
        panel.live.toggled.connect(self.set_live)

    # -- actions ---------------------------------------------------------------
    def model_ready(self, model) -> None:
        self.live_fit = LiveFit(model, parent=self)
        self.live_fit.progress.connect(self._progress)
        self.live_fit.finished.connect(self._finished)
        self.live_fit.cancelled.connect(self._stopped)
        self.live_fit.failed.connect(self._failed)

    def set_live(self, on: bool) -> None:
        self.live = bool(on)
        if self.panel.live.isChecked() != self.live:
            self.panel.live.setChecked(self.live)
        action = self.window.actions.get("live_fit")
        if action is not None and action.isChecked() != self.live:
            action.setChecked(self.live)

    def refit(self) -> bool:
        """(Re)start the open pair's fit from its current own fit (or from the keypoints)."""
        w = self.window
        pair_key, ann = w.controller.pair_key, w.controller.annotation
        if self.live_fit is None or pair_key is None or ann is None or w.item is None:
            return False
        try:
            problem = self._problem(pair_key)
        except ContactLabError as exc:
            self._show(f"cannot fit: {exc}")
            return False
        if w.controller.candidate is not None:
            w.controller.candidate = None  # a newer fit replaces the proposal
        self.updates, self.first_update_latency = 0, None
        self.panel.plot.clear()
        self._running_pair = pair_key
        self.live_fit.start(pair_key, (ann.person_a, ann.person_b), problem, ann.correspondences)
        self._show("fitting...")
        self.panel.set_buttons(running=True, candidate=False)
        return True

    def cancel(self) -> None:
        if self.live_fit is not None and self.live_fit.running:
            self.live_fit.cancel()

    def keep(self) -> None:
        if not self.window.controller.keep_fit():
            self._show("nothing to keep (or the correspondences changed since the fit started)")

    def revert(self) -> None:
        self.window.controller.revert_fit()

    def shutdown(self) -> None:
        if self.live_fit is not None:
            self.live_fit.shutdown()

    @property
    def running(self) -> bool:
        return self.live_fit is not None and self.live_fit.running

    # -- reactions -------------------------------------------------------------
    def _problem(self, pair_key: int):
        from contactlab.fit.jobs import job_problem, pair_job

        w = self.window
        pair = w.project.pair(pair_key)
        return job_problem(pair_job(w.project, w.project.item(pair.item_id), pair), w.model)

    def _annotation_changed(self) -> None:
        c = self.window.controller
        key = None if c.annotation is None else (c.pair_key, c.annotation.correspondences)
        previous, self._seen = self._seen, key
        if self.running and self._running_pair != c.pair_key:
            self.cancel()  # another pair is open: its fit would never be shown
        if key is None or previous is None or previous[0] != key[0]:
            self.panel.set_buttons(running=self.running, candidate=c.candidate is not None)
            return
        if previous == key:
            return
        if self.live:
            self.refit()

    def _progress(self, progress: FitProgress) -> None:
        if progress.generation != self.live_fit.generation:
            return
        if self.first_update_latency is None:
            self.first_update_latency = time.monotonic() - self.live_fit.started_at
        self.window.show_fit_vertices(progress.vertices, self._overlay_faces())
        if self.updates == 0:
            self.window.scene_view.reset_camera()  # the fit may start far from the stored bodies
        self.panel.plot.add(progress.iteration, progress.losses)
        self.updates += 1
        self._show(f"fitting: step {progress.iteration} ({progress.stage}), total {progress.losses.get('total', 0):.4g}")
        self.updated.emit(progress.iteration)

    def _overlay_faces(self) -> np.ndarray:
        """The proxy mesh's faces over full-mesh vertices: a 14x cheaper silhouette while a fit runs."""
        if self._proxy_faces is None:
            from contactlab.body.proxy import load_proxy

            proxy = load_proxy(self.window.model)
            self._proxy_faces = np.asarray(proxy.vertex_index)[np.asarray(proxy.faces)]
        return self._proxy_faces

    def _finished(self, candidate: FitCandidate) -> None:
        self.window.controller.offer_fit(candidate)
        self._show(f"fit done ({candidate.reason}, {candidate.iterations} steps): {summary_line(candidate.metrics)}"
                   " - Keep or Revert")

    def _stopped(self) -> None:
        self._show("fit cancelled")
        self.window.reload_fit()
        self.panel.set_buttons(running=False, candidate=self.window.controller.candidate is not None)

    def _failed(self, message: str) -> None:
        self._show(f"fit failed: {message}")
        self.window.reload_fit()
        self.panel.set_buttons(running=False, candidate=False)

    def _fit_changed(self) -> None:
        candidate = self.window.controller.candidate
        if candidate is not None:
            self.window.show_fit_vertices(candidate.vertices)
        else:
            self.window.reload_fit()
            if not self.running:
                self._show("fit kept" if self.window.controller.undo_stack.undoText().startswith("keep") else
                           "showing the stored fit")
        self.panel.set_buttons(running=self.running, candidate=candidate is not None)

    def _show(self, text: str) -> None:
        self.panel.status.setText(text)
