"""The fit panel and its binder to the workbench's live fit.

:class:`FitPanel` holds the Refit / Cancel / Keep / Revert buttons, the Live
switch, a status line and the loss plot. :class:`FitCoordinator` binds them
to a :class:`~contactlab.workbench.live.LiveFitting` (which holds every rule:
generations, keep, revert, what the status says, when the plot is redrawn)
and relays its events as Qt signals for whoever waits on them (tests,
benchmarks). It draws a running fit's steps as frames: one zero-delay timer
per frame, so that every step that arrives while the window is busy replaces
the one waiting and the window draws the latest. It knows no window.
"""

from __future__ import annotations

from PySide6.QtCore import QObject, QTimer, Signal
from PySide6.QtGui import QAction
from PySide6.QtWidgets import (
    QCheckBox, QGroupBox, QHBoxLayout, QLabel, QMenu, QPushButton, QToolButton, QVBoxLayout, QWidget,
)

from contactlab.app.panels.loss_plot import LossPlot


class FitPanel(QGroupBox):
    """Fit buttons, a status line and the loss plot."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Fit", parent)
        self.refit, self.cancel = QPushButton("Refit"), QPushButton("Cancel")
        self.keep, self.revert = QPushButton("Keep"), QPushButton("Revert")
        self.live = QCheckBox("Live")
        self.live.setToolTip("Re-fit after every change of the correspondences")
        self.status = QLabel("no fit running")
        self.status.setWordWrap(True)
        self.plot = LossPlot()
        # the fit hint (flip A's/B's facing, A/B in front) folded into one menu button: the window gives it
        # the actions of the actions table (flip_a, ..., front_b) with set_hint_actions
        self.hints = QToolButton()
        self.hints.setText("Hints")
        self.hints.setToolTip("Hints for the next fit: flip a person's facing, who is in front")
        self.hints.setPopupMode(QToolButton.ToolButtonPopupMode.InstantPopup)
        self.hints.setMenu(QMenu(self.hints))
        layout = QVBoxLayout(self)
        for widgets in ((self.live, self.refit, self.cancel), (self.keep, self.revert, self.hints)):
            row = QHBoxLayout()
            for widget in widgets:
                row.addWidget(widget)
            layout.addLayout(row)
        layout.addWidget(self.status)
        layout.addWidget(self.plot, 1)
        self.set_buttons(running=False, candidate=False)

    def set_hint_actions(self, actions: list[QAction]) -> None:
        """The fit hint's checkable actions in the Hints menu; the button says how many are on."""
        for action in actions:
            self.hints.menu().addAction(action)
            action.toggled.connect(lambda _on: self._count_hints())
        self._count_hints()

    def _count_hints(self) -> None:
        on = sum(action.isChecked() for action in self.hints.menu().actions())
        self.hints.setText(f"Hints ({on})" if on else "Hints")

    def set_buttons(self, running: bool, candidate: bool) -> None:
        self.cancel.setEnabled(running)
        self.keep.setEnabled(candidate and not running)
        self.revert.setEnabled(candidate and not running)


class FitCoordinator(QObject):
    """Binds a :class:`FitPanel` to a ``LiveFitting``; ``updated(iteration)`` after each drawn step,
    ``finished(candidate)``, ``cancelled()``."""

    updated = Signal(int)
    finished = Signal(object)
    cancelled = Signal()

    def __init__(self, fitting, panel: FitPanel, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.fitting, self.panel = fitting, panel
        panel.refit.clicked.connect(fitting.refit)
        panel.cancel.clicked.connect(fitting.cancel)
        panel.keep.clicked.connect(fitting.keep)
        panel.revert.clicked.connect(fitting.revert)
        panel.live.toggled.connect(fitting.set_live)
        fitting.live_changed.connect(lambda on: panel.live.setChecked(on) if panel.live.isChecked() != on else None)
        fitting.status.connect(panel.status.setText)
        fitting.buttons.connect(lambda running, candidate: panel.set_buttons(running, candidate))
        fitting.defer_frames = True
        self._frame_timer = QTimer(self, singleShot=True, interval=0)
        self._frame_timer.timeout.connect(fitting.draw_frame)
        fitting.frame_wanted.connect(self._frame_timer.start)
        fitting.losses.connect(self._losses)
        fitting.updated.connect(self.updated.emit)
        fitting.finished.connect(self.finished.emit)
        fitting.cancelled.connect(self.cancelled.emit)

    def _losses(self, pair_id) -> None:
        """The plot shows the open pair's curve only (a running fit's: on its slow passes)."""
        if pair_id == self.fitting.session.pair_key:
            self.panel.plot.set_curve(self.fitting.curves.get(pair_id, []), key=pair_id)

    # -- the workbench's, for callers that hold the coordinator ------------------------
    @property
    def live_fit(self):
        return self.fitting.live_fit

    @property
    def running(self) -> bool:
        return self.fitting.running

    @property
    def live(self) -> bool:
        return self.fitting.live

    @property
    def updates(self) -> int:
        return self.fitting.updates

    @property
    def first_update_latency(self):
        return self.fitting.first_update_latency

    def refit(self) -> bool:
        return self.fitting.refit()

    def cancel(self) -> None:
        self.fitting.cancel()

    def set_live(self, on: bool) -> None:
        self.fitting.set_live(on)
