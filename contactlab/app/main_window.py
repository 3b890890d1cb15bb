"""The ContactLab window: lays out the views and panels and binds them to the workbench.

Everything a click does lives in :mod:`contactlab.workbench` (session,
editor, history, live fit, review, suggestions); everything drawn lives in
:mod:`contactlab.app.drawing`; the actions come from :mod:`contactlab.app.actions`
and saved state from :mod:`contactlab.app.settings`. This module only builds
the widgets, connects them, loads the body model off the GUI thread and
restores where the annotator left (item, pair, level, mode, preset, cameras).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QPoint, QSettings, Qt, QTimer, Signal
from PySide6.QtGui import QCloseEvent, QGuiApplication, QImage, QPainter
from PySide6.QtWidgets import (
    QCheckBox, QComboBox, QDockWidget, QHBoxLayout, QLabel, QMainWindow, QMessageBox, QProgressBar, QSlider, QSplitter,
    QToolBar, QVBoxLayout, QWidget,
)

from contactlab.app.actions import PANELS, SPECS, apply_shortcut, build_actions
from contactlab.app.camera_memory import CameraMemory
from contactlab.app.drawing import NEUTRAL_OFFSET, ROLE_COLORS, Drawing  # noqa: F401  (NEUTRAL_OFFSET: tests)
from contactlab.app.loader import BodyLoader, cached_neutral_mesh
from contactlab.app.panels import (
    CorrespondencesPanel, DescriptionPanel, FitCoordinator, FitPanel, ItemsPanel, PersonsPanel, ReviewCoordinator,
    ReviewPanel,
)
from contactlab.app.settings import AppSettings
from contactlab.app.threads import GuiCall, QtRunner, thread_for
from contactlab.app.views import CAMERA_PRESETS, ImageView, MeshView, PickView, SceneView
from contactlab.io.store import Project
from contactlab.workbench.commands import COMMANDS, Workbench

LEVELS = ("75", "37", "17", "9")
LAYOUT_VERSION = 1  # of the saved dock layout: raise it when the docks change (an old layout is then ignored)
WATCH_INTERVAL_MS = 500  # how often the window asks the store for edits by others


def _titled(title: QLabel, widget: QWidget) -> QWidget:
    """``widget`` under a title row (which also holds a 3D view's own preset and reset buttons)."""
    box = QWidget()
    layout = QVBoxLayout(box)
    layout.setContentsMargins(2, 2, 2, 2)
    layout.setSpacing(2)
    header = QHBoxLayout()
    header.addWidget(title, 1)
    if isinstance(widget, MeshView):
        header.addWidget(widget.view_buttons)
    layout.addLayout(header)
    layout.addWidget(widget, 1)
    return box


class MainWindow(QMainWindow):
    """See the module docstring. ``item_shown`` fires when an item is fully drawn."""

    item_shown = Signal(int)
    item_visible = Signal(int)  # the item is shown and can be annotated (the fits may still be loading)
    load_failed = Signal(str)
    job_finished = Signal(str)  # a background job of the Item menu is done: what the status bar says

    def __init__(self, project: Project, settings: QSettings | None = None, *, quiet: bool = False,
                 review: bool = False, user: str | None = None) -> None:
        super().__init__()
        self.project = project
        self.quiet = quiet  # no modal dialogs (screenshots, tests)
        self.settings = AppSettings(settings, project.folder)
        self._review_on_start = review
        self._shown_pending: int | None = None  # item_shown waits for the body model
        self._shown_corrs = self._shown_roles = None  # what the panels show (redrawn only when it changes)
        self._running_job: str | None = None  # the Item-menu job running (one at a time)
        self._layout_before_review = None  # the dock layout review mode changed (put back when it ends)
        self.runner = QtRunner(self)
        self.bench = Workbench.create(project, self.runner, self.settings.reviewer(),
                                      notify=GuiCall(lambda: self.live.poll(), self))
        self.session, self.live, self.reviewing = self.bench.session, self.bench.live, self.bench.review
        self.live.warm_on_load = not quiet  # the first fit pays no process start (tests, screenshots: when they fit)
        self.suggestions, self.controller = self.bench.suggestions, self.bench.editor
        self.session.set_user(self.settings.annotator(user))  # --user, else CONTACTLAB_USER, else Settings, else login
        self.reviewing.reviewer = self.settings.reviewer(self.session.user)
        self.setWindowTitle(f"ContactLab - {project.location}")
        self._build_views()
        self._build_panels()
        self._build_workbench()
        self.actions = build_actions(self, self._slots(), self.settings)
        self.fit_panel.set_hint_actions([self.actions[name] for name in ("flip_a", "flip_b", "front_a", "front_b")])
        self._build_toolbar()
        self._build_status_bar()
        self._connect()
        self.cameras = CameraMemory(self.settings, {"pick_a": self.pick_a, "pick_b": self.pick_b,
                                                    "scene": self.scene_view})
        self._cameras_to_restore = list(self.cameras.views)
        self.docks["review"].hide()
        self.drawing.level = str(self.settings.state("level", "75"))
        self.drawing.full_map = str(self.settings.state("region_map", 0)) == "1"
        self.actions["region_map"].setChecked(self.drawing.full_map)
        self.controller.set_mode(str(self.settings.state("mode", "facet")))
        self._undo_state()
        self._hint_state()
        self._restore_geometry()
        self._watch_others()
        self._start_loading()

    # ------------------------------------------------------------------ layout
    def _build_views(self) -> None:
        """The central widget: the image area (the image view; what belongs under it goes in
        ``image_area``'s layout) beside the 3D views (the two pick views above the scene)."""
        self.image_view = ImageView()
        self.image_area = QWidget()
        image_layout = QVBoxLayout(self.image_area)
        image_layout.setContentsMargins(0, 0, 0, 0)
        image_layout.setSpacing(2)
        image_layout.addWidget(self.image_view, 1)
        image_layout.addWidget(self._build_timeline())
        self.pick_a, self.pick_b = PickView(), PickView()
        self.scene_view = SceneView()
        self.title_a, self.title_b = QLabel("Person A"), QLabel("Person B")
        for label, role in ((self.title_a, "A"), (self.title_b, "B")):
            label.setStyleSheet(f"color: rgb{ROLE_COLORS[role]}; font-weight: bold;")
        picks = QSplitter(Qt.Orientation.Horizontal)
        picks.addWidget(_titled(self.title_a, self.pick_a))
        picks.addWidget(_titled(self.title_b, self.pick_b))
        right = QSplitter(Qt.Orientation.Vertical)
        right.addWidget(picks)
        right.addWidget(_titled(QLabel("Scene (fitted)"), self.scene_view))
        right.setSizes([520, 380])
        self.splitter = QSplitter(Qt.Orientation.Horizontal)
        self.splitter.addWidget(self.image_area)
        self.splitter.addWidget(right)
        self.splitter.setSizes([560, 700])
        for view in (self.image_view, self.pick_a, self.pick_b, self.scene_view):
            view.setMinimumSize(120, 100)
        self.setCentralWidget(self.splitter)

    def _build_timeline(self) -> QWidget:
        """The video timeline under the image view (hidden for still images), bound to the workbench's."""
        from contactlab.app.panels.timeline import TimelineCoordinator
        from contactlab.app.views.timeline import TimelineView

        self.timeline_view = TimelineView()
        self.timeline = TimelineCoordinator(self.bench.timeline, self.timeline_view, self.image_view,
                                            lambda: getattr(self, "drawing", None), self)
        return self.timeline_view

    def _build_panels(self) -> None:
        """The side panels, each in a dock (moved, closed and shown again from the View menu): items and
        persons left of the image, the pair's correspondences, description and fit right of the 3D views;
        review takes the fit's place in review mode."""
        self.items_panel, self.persons_panel = ItemsPanel(), PersonsPanel()
        self.corr_panel, self.description_panel = CorrespondencesPanel(), DescriptionPanel()
        self.fit_panel, self.review_panel = FitPanel(), ReviewPanel()
        panels = {"items": self.items_panel, "persons": self.persons_panel, "correspondences": self.corr_panel,
                  "description": self.description_panel, "fit": self.fit_panel, "review": self.review_panel}
        left = ("items", "persons")
        self.docks: dict[str, QDockWidget] = {}
        for name, title in PANELS.items():
            dock = QDockWidget(title, self)
            dock.setObjectName(f"{name}-dock")  # saveState/restoreState find docks by name
            panels[name].setTitle("")  # the dock's title bar says it
            dock.setWidget(panels[name])
            self.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea if name in left
                               else Qt.DockWidgetArea.RightDockWidgetArea, dock)
            self.docks[name] = dock
        self.tabifyDockWidget(self.docks["fit"], self.docks["review"])
        self.docks["fit"].raise_()
        self.resizeDocks([self.docks["items"], self.docks["persons"]], [420, 220], Qt.Orientation.Vertical)
        self.resizeDocks([self.docks["items"], self.docks["correspondences"]], [230, 330], Qt.Orientation.Horizontal)
        self.resizeDocks([self.docks["correspondences"], self.docks["description"], self.docks["fit"]],
                         [260, 200, 300], Qt.Orientation.Vertical)

    def _build_workbench(self) -> None:
        """The binders of the fit and review panels (they know a workbench model and a panel, not the window)
        and the drawing."""
        self.fitting = FitCoordinator(self.live, self.fit_panel, self)
        self.review = ReviewCoordinator(self.reviewing, self.review_panel, self, self.bench.adjudication)
        self.review.adjudicate_requested.connect(self.open_adjudication)
        self.drawing = Drawing(self.session, self.image_view, self.pick_a, self.pick_b, self.scene_view,
                               self.reviewing)

    def _slots(self) -> dict:
        """Each action's slot: the workbench command of its name, or what the window itself does."""
        slots = {name: (lambda n=name: COMMANDS[n](self.bench)) for name in COMMANDS}
        slots.update({
            "edit_description": self._type_description, "edit_comment": self._type_comment,
            "import": self.open_import_dialog, "export": self.open_export_dialog,
            "relink_images": self.relink_images, "detect_keypoints": self.detect_keypoints, "span_fit": self.fit_span,
            "undo": self._undo, "redo": self._redo, "deselect": self._escape, "shortcuts": self._edit_shortcuts,
            "live_fit": lambda: self.live.set_live(self.actions["live_fit"].isChecked()),
            "review_mode": lambda: self.set_review_mode(self.actions["review_mode"].isChecked()),
            "reset_views": self.reset_views, "keys": self.show_keys, "reset_layout": self.reset_layout,
            "region_map": lambda: self.set_region_map(self.actions["region_map"].isChecked()),
            "draw_box": lambda: self.image_view.set_draw_mode(self.actions["draw_box"].isChecked()),
            "pair_persons": self._pair_listed_persons,
            "hide_other_persons": lambda: self._set_person_flag("hide_other_persons"),
            "frame_pair": lambda: self._set_person_flag("frame_pair"),
        })
        for name in PANELS:
            slots[f"show_{name}"] = lambda n=name: self.docks[n].setVisible(self.actions[f"show_{n}"].isChecked())
        slots.update({"annotator_name": self.edit_annotator_name, "adjudicate": self.open_adjudication})
        for key in ("accept", "send_back", "reject"):
            slots[f"review_{key}"] = lambda k=key: self.review.decide(k)
        for name in CAMERA_PRESETS:
            slots[f"camera_{name}"] = lambda n=name: self.set_camera_preset(n)
        return slots

    def _build_toolbar(self) -> None:
        bar = QToolBar("Annotate")
        bar.setObjectName("annotate-toolbar")
        self.addToolBar(bar)
        for name in ("region_mode", "facet_mode"):
            bar.addAction(self.actions[name])
        bar.addSeparator()
        bar.addWidget(QLabel(" Regions "))
        self.level_box = QComboBox()
        self.level_box.addItems(LEVELS)
        self.level_box.setCurrentText(str(self.settings.state("level", "75")))
        self.level_box.setToolTip("Displayed region level (75, 37, 17 or 9 regions)")
        bar.addWidget(self.level_box)
        bar.addSeparator()
        for name in [f"camera_{n}" for n in CAMERA_PRESETS] + ["reset_views"]:
            bar.addAction(self.actions[name])
        self.link_box = QCheckBox("link A/B cameras")
        bar.addWidget(self.link_box)
        bar.addSeparator()
        self.opacity_a, self.opacity_b = self._slider("A opacity", bar), self._slider("B opacity", bar)
        bar.addSeparator()
        self.overlay_box = QComboBox()
        self.overlay_box.addItems(["silhouette", "wireframe", "off"])
        self.overlay_box.setToolTip("Fitted meshes projected over the image")
        bar.addWidget(QLabel(" Overlay "))
        bar.addWidget(self.overlay_box)
        self.overlay_opacity = self._slider("overlay opacity", bar, 45)

    def _slider(self, tip: str, bar: QToolBar, value: int = 100) -> QSlider:
        slider = QSlider(Qt.Orientation.Horizontal)
        slider.setRange(0, 100)
        slider.setValue(value)
        slider.setFixedWidth(70)
        slider.setToolTip(tip)
        bar.addWidget(slider)
        return slider

    def _build_status_bar(self) -> None:
        self.mode_label, self.hover_label, self.image_label = QLabel(), QLabel(), QLabel()
        self.credit_label = QLabel()  # the photo's attribution (CC BY: shown wherever the photo is)
        self.credit_label.setStyleSheet("color: #808080;")
        self.image_label.setStyleSheet("color: #c08000;")
        self.progress = QProgressBar()
        self.progress.setRange(0, 0)
        self.progress.setMaximumWidth(160)
        self.user_label = QLabel()
        bar = self.statusBar()
        bar.addPermanentWidget(self.user_label)
        bar.addPermanentWidget(self.credit_label)
        bar.addPermanentWidget(self.image_label)
        bar.addPermanentWidget(self.hover_label)
        bar.addPermanentWidget(self.mode_label)
        bar.addPermanentWidget(self.progress)

    # ------------------------------------------------------------------ binding
    def _connect(self) -> None:
        s, c = self.session, self.controller
        for name, dock in self.docks.items():  # the View menu's check marks follow the docks (closed by their x)
            dock.visibilityChanged.connect(lambda _v, n=name: self.actions[f"show_{n}"].setChecked(
                not self.docks[n].isHidden()))
        c.changed.connect(self._annotation_changed)
        c.pending_changed.connect(self._show_mode)
        c.mode_changed.connect(self._mode_changed)
        s.history.changed.connect(self._undo_state)
        s.history.changed.connect(self._hint_state)
        s.items_changed.connect(self._refresh_items)
        s.item_loaded.connect(lambda _item: setattr(self, "_shown_roles", None))
        s.item_loaded.connect(lambda _item: self.image_label.setText(s.missing_image_text() or ""))
        s.item_loaded.connect(lambda _item: self.credit_label.setText(s.credit_text() or ""))
        s.item_opened.connect(self._item_opened)
        s.pair_opened.connect(lambda pair: (self.settings.set_state("pair", pair), self._undo_state(),
                                            self._hint_state()))
        s.message.connect(lambda text, ms: self.statusBar().showMessage(text, ms))
        s.leaving.connect(self.description_panel.commit_text)
        self.reviewing.active_changed.connect(self._review_toggled)
        self.live.live_changed.connect(lambda on: self.actions["live_fit"].setChecked(on))
        self.live.preview.connect(self.scene_view.set_preview)  # a running fit's steps drawn on the proxy
        self.live.updated.connect(lambda _step: self.scene_view.flush_render())  # its frame: one repaint with the rest
        self.live.preview_ready.connect(self.scene_view.prepare_preview)  # its bodies made before the first fit
        for side, view in (("a", self.pick_a), ("b", self.pick_b)):
            view.picked.connect(lambda f, v, r, sd=side: c.pick(sd, f, v, r))
            view.ctrl_clicked.connect(lambda f, sd=side: self.select_at(sd, f))
            view.hovered.connect(lambda r, who=side.upper(): self._hovered(who, r))
        self._connect_persons()
        self.items_panel.item_chosen.connect(s.open_item)
        self.items_panel.filter.currentTextChanged.connect(s.set_item_filter)
        self.items_panel.scope.currentTextChanged.connect(s.set_item_scope)
        s.item_refreshed.connect(self._item_refreshed)
        s.user_changed.connect(self._user_changed)
        self.persons_panel.pair_chosen.connect(s.open_pair)
        self.persons_panel.swap_requested.connect(c.swap)
        self.corr_panel.selected.connect(lambda row: c.select(None if row < 0 else row))
        self.corr_panel.delete_requested.connect(c.delete_correspondence)
        self.description_panel.class_chosen.connect(c.set_contact_class)
        self.description_panel.description_edited.connect(c.set_description)
        self.description_panel.comment_edited.connect(c.set_comment)
        self.level_box.currentTextChanged.connect(self.set_level)
        self.link_box.toggled.connect(lambda on: self.pick_a.link_camera(self.pick_b) if on else self.pick_a.unlink_cameras())
        self.opacity_a.valueChanged.connect(lambda v: self.scene_view.set_opacity(0, v / 100))
        self.opacity_b.valueChanged.connect(lambda v: self.scene_view.set_opacity(1, v / 100))
        self.overlay_box.currentTextChanged.connect(self.drawing.set_overlay_style)
        self.overlay_opacity.valueChanged.connect(lambda v: self.image_view.set_overlay_opacity(v / 100))

    # ------------------------------------------------------------------ persons, boxes and keypoints
    def _connect_persons(self) -> None:
        """The image view's and the persons panel's edits go to the session's person edits
        (:mod:`contactlab.workbench.persons`); the two view toggles come back from the settings."""
        s, view, panel = self.session, self.image_view, self.persons_panel
        view.person_clicked.connect(lambda k: s.choose_person(self._shown_person(k)))
        view.box_drawn.connect(lambda box: self._run_step(lambda: s.persons.add_person(box)))
        view.box_changed.connect(lambda k, box: self._run_step(lambda: s.persons.set_box(self._person_idx(k), box)))
        view.keypoint_moved.connect(lambda k, joint, x, y: self._run_step(
            lambda: s.persons.move_keypoint(self._person_idx(k), joint, x, y)))
        view.keypoint_chosen.connect(lambda k, joint: self._keypoint_chosen(self._person_idx(k), joint))
        view.draw_mode_changed.connect(lambda on: self.actions["draw_box"].setChecked(on))
        panel.person_selected.connect(s.select_person)
        panel.pair_requested.connect(lambda a, b: self._run_step(lambda: s.persons.add_pair(a, b)))
        panel.delete_pair_requested.connect(lambda: self._run_step(s.persons.delete_pair))
        panel.delete_person_requested.connect(lambda idx: self._run_step(lambda: s.persons.delete_person(idx)))
        s.persons_changed.connect(self._persons_changed)
        for name in ("hide_other_persons", "frame_pair"):
            on = str(self.settings.state(name, "true" if name == "frame_pair" else "false")).lower() == "true"
            self.actions[name].setChecked(on)
            self._set_person_flag(name)

    def _shown_person(self, k: int) -> int:
        """The index in the item's persons of the image view's ``k``-th drawn person."""
        return self.drawing.shown_persons[k]

    def _person_idx(self, k: int) -> int:
        return self.item.persons[self._shown_person(k)].idx

    def _keypoint_chosen(self, idx: int, joint: int) -> None:
        self.session.selected_keypoint = (idx, joint)
        self.session.select_person(idx)
        self.statusBar().showMessage(f"Keypoint {joint} of #{idx}: drag it, or H marks it not visible", 5000)

    def _pair_listed_persons(self) -> None:
        ids = self.persons_panel.selected_ids()
        if len(ids) != 2:
            self.statusBar().showMessage("Select two persons in the persons list (Ctrl+click) to pair them", 5000)
            return
        self.persons_panel._pair_selected()

    def _set_person_flag(self, name: str) -> None:
        on = self.actions[name].isChecked()
        self.settings.set_state(name, "true" if on else "false")
        if name == "hide_other_persons":
            self.drawing.set_hide_others(on)
        else:
            self.drawing.frame_on_switch = on
            if on:
                self.drawing.frame_pair()

    def _persons_changed(self) -> None:
        """The item's persons, their selection or its pairs changed: the list shows them."""
        if self.item is not None:
            self.persons_panel.set_state(self.item.persons, self.item.pairs, self.controller.pair_key,
                                         self.drawing.roles(), self.session.selected_person)
        self._undo_state()

    def _annotation_changed(self) -> None:
        """Refresh the panels that show the pair's annotation (the views redraw themselves)."""
        ann, c = self.controller.annotation, self.controller
        shown = (c.pair_key, c.correspondences, c.selected, self.scheme is None)
        if shown != self._shown_corrs:  # a class or text edit leaves the list alone
            self._shown_corrs = shown
            self.corr_panel.set_correspondences(c.correspondences, self._region_names(), c.selected)
        self.description_panel.set_annotation(ann)
        roles = (id(self.item), c.pair_key, ann.person_a if ann else None, ann.person_b if ann else None)
        if self.item is not None and roles != self._shown_roles:  # pairs change with the pair or its roles
            self._shown_roles = roles
            self.session.refresh_pairs()
            self.persons_panel.set_state(self.item.persons, self.item.pairs, c.pair_key, self.drawing.roles())
        self.title_a.setText(f"Person A (#{ann.person_a})" if ann else "Person A")
        self.title_b.setText(f"Person B (#{ann.person_b})" if ann else "Person B")
        self._show_mode()

    def _region_names(self) -> list[str]:
        return self.scheme.names if self.scheme is not None else [str(i) for i in range(75)]

    def _undo_state(self) -> None:
        history, pair = self.session.history, self.controller.pair_key
        for name, text in zip(("undo", "redo"), history.step_texts(pair)):
            action = self.actions[name]
            action.setEnabled(text is not None)
            action.setText(f"&{name.capitalize()} {text}" if text else f"&{name.capitalize()}")

    def _hint_state(self) -> None:
        """The fit hint's checkable actions show the open pair's stored hint (after edits, undo, redo)."""
        hint, ann = self.controller.fit_hint(), self.controller.annotation
        persons = {"a": ann.person_a, "b": ann.person_b} if ann is not None else {}
        for role in ("a", "b"):
            for name, on in ((f"flip_{role}", hint is not None and persons.get(role) in hint["flip"]),
                             (f"front_{role}", hint is not None and hint["front"] == persons.get(role))):
                self.actions[name].setEnabled(hint is not None)
                self.actions[name].setChecked(bool(on))

    def _undo(self) -> None:
        self._run_step(self.controller.undo)

    def _redo(self) -> None:
        self._run_step(self.controller.redo)

    def _run_step(self, step) -> None:
        from contactlab.errors import ContactLabError

        self.description_panel.commit_text()
        try:
            step()
        except ContactLabError as exc:  # another process changed the pair since
            self.statusBar().showMessage(str(exc), 8000)

    # ------------------------------------------------------------------ loading
    def _start_loading(self) -> None:
        """Load the body model in a thread; meanwhile show the first item on the cached neutral mesh."""
        self.statusBar().showMessage("Loading the body model...")
        self._loader = BodyLoader(self.project.body_model)
        self._loader.progress.connect(lambda text: self.statusBar().showMessage(text))
        self._loader.loaded.connect(self._body_loaded)
        self._loader.failed.connect(self._load_failed)
        self._loader_thread = thread_for(self._loader, self)
        QTimer.singleShot(0, self._show_cached_mesh)

    def _show_cached_mesh(self) -> None:
        """Draw the first item on the on-disk neutral mesh (no torch), then load the model.

        The model loads after the first draw: importing torch in a thread holds
        the GIL for seconds and would slow the first draw down.
        """
        cached = cached_neutral_mesh(self.project.body_model)
        if cached is not None and self.drawing.painter is None:
            self._mesh_ready(*cached)
        self._loader_thread.start()

    def _load_failed(self, message: str) -> None:
        self.progress.hide()
        self.statusBar().showMessage("The body model could not be loaded")
        self.load_failed.emit(message)
        if not self.quiet:
            QMessageBox.critical(self, "ContactLab", f"The body model could not be loaded:\n{message}")

    def _body_loaded(self, model, scheme) -> None:
        self.progress.hide()
        first = self.drawing.painter is None
        self.session.set_model(model, scheme)
        if first:
            self._mesh_ready(model.neutral_vertices(), model.faces, scheme)
        self.statusBar().showMessage("Ready", 3000)
        if self._shown_pending is not None:
            item_id, self._shown_pending = self._shown_pending, None
            self._restore_cameras("scene")
            self.item_shown.emit(item_id)

    def _mesh_ready(self, neutral: np.ndarray, faces: np.ndarray, scheme) -> None:
        """Set up the pick views on the neutral mesh, then open the first item."""
        self.session.set_scheme(scheme)
        self.drawing.set_mesh(neutral, faces, scheme)
        self.set_camera_preset(str(self.settings.state("preset", "front")))
        if self._review_on_start:
            self.set_review_mode(True)  # drawn once the first item opens
        self._open_initial_item()

    def _open_initial_item(self) -> None:
        items = self.project.items()
        if not items:
            self.statusBar().showMessage("The project has no items: import some with Item > Import... or `contactlab import`")
            self._refresh_items()
            self._emit_shown(-1)
            return
        saved = self.settings.state("item", None)
        if self.review.active:
            items, saved = self.session.walk_items(), None
        ids = {i.id for i in items}
        item_id = int(saved) if saved is not None and int(saved) in ids else items[0].id
        pair = self.settings.state("pair", None)
        self.session.open_item(item_id, None if pair is None else int(pair))

    def _item_opened(self, item_id: int) -> None:
        self.settings.set_state("item", item_id)
        self._emit_shown(item_id)

    def _emit_shown(self, item_id: int) -> None:
        """``item_visible`` now; ``item_shown`` now or, before the model has loaded, once its fits are drawn."""
        self._restore_cameras("pick_a", "pick_b")
        self.item_visible.emit(item_id)
        if self.model is None:
            self._shown_pending = item_id
        else:
            self._restore_cameras("scene")
            self.item_shown.emit(item_id)

    def _restore_cameras(self, *names: str) -> None:
        """Once per launch, when a view first shows its bodies: its camera as the project was left."""
        wanted = [name for name in names if name in self._cameras_to_restore]
        self._cameras_to_restore = [name for name in self._cameras_to_restore if name not in wanted]
        self.cameras.restore(*wanted)

    # ------------------------------------------------------------------ the workbench, for callers
    @property
    def item(self):
        return self.session.item

    @property
    def model(self):
        return self.session.model

    @property
    def scheme(self):
        return self.session.scheme

    @property
    def neutral(self):
        return self.drawing.neutral

    @property
    def faces(self):
        return self.drawing.faces

    @property
    def level(self) -> str:
        return self.drawing.level

    @property
    def scene_color_override(self):
        return self.drawing.scene_color_override

    def open_item(self, item_id: int, pair_id: int | None = None) -> None:
        self.session.open_item(item_id, pair_id)

    def step_item(self, step: int) -> None:
        self.session.step_item(step)

    # ------------------------------------------------------------------ view state
    def _refresh_items(self) -> None:
        self.items_panel.set_items(self.session.listed_items(), None if self.item is None else self.item.item.id,
                                   self.session.item_scope)

    def set_level(self, level: str) -> None:
        self.settings.set_state("level", level)
        self.drawing.set_level(level)
        self._show_mode()

    def set_region_map(self, on: bool) -> None:
        """View > Full region map: every region coloured, or the calm neutral body (saved per project)."""
        self.settings.set_state("region_map", int(bool(on)))
        if self.actions["region_map"].isChecked() != bool(on):
            self.actions["region_map"].setChecked(bool(on))
        self.drawing.set_region_map(on)

    def set_camera_preset(self, name: str) -> None:
        self.settings.set_state("preset", name)
        for view in self.drawing.views:
            view.set_camera_preset(name)

    def reset_views(self) -> None:
        for view in self.drawing.views:
            view.reset_camera()
        self.image_view.fit_image()

    def set_review_mode(self, on: bool) -> None:
        """Show the review panel, heat map and reprojection errors (or go back to annotating)."""
        self.reviewing.set_active(on)

    def _review_toggled(self, on: bool) -> None:
        """Review mode: the review panel in the fit's place and no description (room for the metrics table);
        leaving it puts the panels back as they were (and that layout is what closing saves)."""
        if on and self._layout_before_review is None:
            self._layout_before_review = self.saveState(LAYOUT_VERSION)
            self.docks["review"].show()
            self.docks["fit"].hide()
            self.docks["description"].hide()
        elif not on and self._layout_before_review is not None:
            self.restoreState(self._layout_before_review, LAYOUT_VERSION)
            self._layout_before_review = None
            self.docks["review"].hide()
        if self.actions["review_mode"].isChecked() != on:
            self.actions["review_mode"].setChecked(on)

    def select_at(self, side: str, face: int) -> None:
        """Ctrl+click: select the newest correspondence drawn on ``face`` (then picks edit it)."""
        index = self.drawing.correspondence_at(side, face)
        if index is not None:
            self.controller.select(index)
            self.corr_panel.set_correspondences(self.controller.correspondences, self._region_names(), index)

    def _type_description(self) -> None:
        if not self.reviewing.active:
            self.description_panel.description.setFocus()

    def _type_comment(self) -> None:
        (self.review_panel.comment if self.reviewing.active else self.description_panel.comment).setFocus()

    def _escape(self) -> None:
        """Escape: leave a text box (its text is written) and forget a waiting pick and the selection."""
        if self.focusWidget() in (self.description_panel.description, self.description_panel.comment,
                                  self.review_panel.comment):
            self.description_panel.commit_text()
            self.scene_view.setFocus()
        self.controller.cancel()

    def _mode_changed(self, mode: str) -> None:
        self.settings.set_state("mode", mode)
        self.actions[f"{mode}_mode"].setChecked(True)
        self._show_mode()

    def _show_mode(self) -> None:
        c = self.controller
        waiting = [s.upper() for s in ("a", "b") if c.pending[s] is not None]
        step = "editing the selected correspondence" if c.selected is not None else (
            f"picked {waiting[0]}, now pick {'B' if waiting[0] == 'A' else 'A'}" if waiting else "pick A then B; Ctrl+click a mark to edit it")
        self.mode_label.setText(f"  {c.mode} mode | level {self.level} | {step}  ")

    def _hovered(self, who: str, region: int) -> None:
        if region < 0 or self.scheme is None:
            self.hover_label.setText("")
            return
        level = self.scheme.levels[self.level]
        self.hover_label.setText(f"{who}: {level.names[int(level.fine_to_coarse[region])]}")

    # ------------------------------------------------------------------ dialogs
    def open_import_dialog(self):
        """The import dialog (non-modal): ``contactlab import`` in a thread; the item list refreshes after."""
        from contactlab.app.dialogs.import_dialog import ImportDialog

        self.import_dialog = ImportDialog(self.project.location, self)
        self.import_dialog.finished_import.connect(lambda _stats, _missing: self._imported())
        self.import_dialog.show()
        return self.import_dialog

    def _imported(self) -> None:
        """New items arrived: list them; open the first one if nothing was open."""
        if self.item is None and self.drawing.painter is not None:
            self._open_initial_item()
        else:
            self._refresh_items()

    def open_export_dialog(self):
        """The export dialog (non-modal); the same files as ``contactlab export``."""
        from contactlab.app.dialogs.export_dialog import ExportDialog

        self.export_dialog = ExportDialog(self.project.location, self)
        self.export_dialog.show()
        return self.export_dialog

    # ------------------------------------------------------------------ background jobs of the Item menu
    def relink_images(self, folder: str | None = None) -> None:
        """Item > Relink images...: a folder (asked), then ``contactlab relink`` in a thread."""
        from PySide6.QtWidgets import QFileDialog

        from contactlab.workbench.jobs import run_relink

        if self._job_running():
            return
        folder = folder or QFileDialog.getExistingDirectory(self, "Folder of the missing images",
                                                            str(self.project.folder))
        if not folder:
            return
        self.statusBar().showMessage(f"Relinking images from {folder}...")
        self._start_job("relink", lambda: run_relink(self.project.location, Path(folder)), self._relinked)

    def _relinked(self, result) -> None:
        still = f": {', '.join(result.still_missing[:5])}{'...' if len(result.still_missing) > 5 else ''}" \
            if result.still_missing else ""
        self._reopen_item()
        self._job_done(f"{len(result.relinked)} image(s) relinked, {len(result.still_missing)} still missing{still}")

    def detect_keypoints(self) -> None:
        """Item > Detect keypoints: ``contactlab detect`` on the open item in a thread (detected keypoints kept)."""
        from contactlab.workbench.jobs import run_detect

        if self.item is None:
            self._job_done("No item is open")
            return
        if self._job_running():
            return
        item_id = self.item.item.id
        self.statusBar().showMessage(f"Detecting keypoints of {self.item.item.name}...")
        self._start_job("detect", lambda: run_detect(self.project.location, item_id), self._detected)

    def fit_span(self) -> None:
        """Video > Fit the span: the span at the current frame fitted in a thread (Timeline.span_fit_job)."""
        if self._job_running():
            return
        job = self.bench.timeline.span_fit_job()
        if job is None:
            return
        work, done = job
        self.statusBar().showMessage("Fitting the contact span...")
        self._start_job("the span fit", work, lambda outcome: self._job_done(done(outcome)))

    def _job_running(self) -> bool:
        """True (and said) while an Item-menu job runs: one at a time."""
        running = self._running_job
        if running is not None:
            self.statusBar().showMessage(f"Wait: {running} is still running", 6000)
        return running is not None

    def _start_job(self, name: str, work, done) -> None:
        self._running_job = name
        for action in ("relink_images", "detect_keypoints"):
            self.actions[action].setEnabled(False)

        def finish(callback, value) -> None:
            self._running_job = None
            for action in ("relink_images", "detect_keypoints"):
                self.actions[action].setEnabled(True)
            callback(value)

        self.runner.run(work, lambda value: finish(done, value), lambda message: finish(self._job_done, message))

    def _detected(self, found) -> None:
        if found.skipped:
            self._job_done(f"{found.item}: nothing detected ({found.skipped})")
            return
        pair = f", pair #{found.pair_id} made" if found.pair_id is not None else ""
        if self.item is not None and self.item.item.name == found.item:
            self._reopen_item(found.pair_id)
        else:  # another item was opened meanwhile: it stays open
            self._refresh_items()
        self._job_done(f"{found.item}: {found.detected} detected, {found.added} added, {found.kept} kept, "
                       f"{found.missed} missed{pair} ({found.seconds:.1f} s)")

    def _reopen_item(self, pair_id: int | None = None) -> None:
        """The store changed under the open item: read it again (its image, persons, pairs) and the list."""
        if self.item is None:
            self._refresh_items()
        else:
            self.session.open_item(self.item.item.id, pair_id if pair_id is not None else self.controller.pair_key)

    def _job_done(self, message: str) -> None:
        self.statusBar().showMessage(message, 15000)
        self.job_finished.emit(message)

    # ------------------------------------------------------------------ the team (issue 14)
    def _watch_others(self) -> None:
        """Poll the store for edits others make (the session redraws what they touch)."""
        self._user_changed(self.session.user)
        self.session.poll_changes()  # starts watching from now
        self.watch_timer = QTimer(self)
        self.watch_timer.timeout.connect(self._poll_changes)
        self.watch_timer.start(WATCH_INTERVAL_MS)

    def _poll_changes(self) -> None:
        from contactlab.errors import ContactLabError

        try:
            self.session.poll_changes()
        except ContactLabError as exc:  # e.g. the server went away: say so, try again at the next tick
            self.statusBar().showMessage(str(exc), WATCH_INTERVAL_MS * 4)

    def _item_refreshed(self, _item_id: int) -> None:
        """Others changed the open item (persons, pairs): redraw its boxes and the persons panel."""
        self._shown_roles = None
        if self.drawing.painter is not None:
            self.drawing.draw_persons()
        self._annotation_changed()

    def _user_changed(self, name: str) -> None:
        self.user_label.setText(f"  annotator: {name}  ")
        self.reviewing.reviewer = self.settings.reviewer(name)

    def edit_annotator_name(self, name: str | None = None) -> None:
        """Edit > Annotator name...: who the edits are attributed to (saved for the next windows too)."""
        from contactlab.app.dialogs.settings import AnnotatorDialog

        if name is None:
            dialog = AnnotatorDialog(self.session.user, self)
            if not dialog.exec():
                return
            name = dialog.name()
        self.description_panel.commit_text()
        self.settings.set_annotator(name)
        self.session.set_user(name)
        self.statusBar().showMessage(f"Edits are attributed to {name}", 5000)

    def open_adjudication(self):
        """Review > Adjudicate...: both annotators' work on the open pair side by side and overlaid."""
        from contactlab.app.dialogs.adjudication import AdjudicationDialog

        if getattr(self, "adjudication_dialog", None) is None:
            self.adjudication_dialog = AdjudicationDialog(self.bench.adjudication, self.drawing, self._region_names,
                                                          self)
        self.adjudication_dialog.show()
        self.adjudication_dialog.raise_()
        return self.adjudication_dialog

    def show_keys(self):
        """Help > Keys: every action of the menus with its key."""
        from contactlab.app.dialogs.shortcuts import KeysDialog

        self.keys_dialog = KeysDialog(self.actions, self)
        self.keys_dialog.show()
        return self.keys_dialog

    def _edit_shortcuts(self) -> None:
        from contactlab.app.dialogs.shortcuts import ShortcutDialog

        if ShortcutDialog(self.settings, self).exec():
            for name, action in self.actions.items():
                apply_shortcut(action, SPECS[name], self.settings)

    # ------------------------------------------------------------------ output and closing
    def _restore_geometry(self) -> None:
        """The window's size, place and dock layout as it was closed; the first time 1600x950, or the
        screen's free area when that is smaller."""
        self._default_layout = self.saveState(LAYOUT_VERSION)
        geometry, layout = self.settings.geometry(), self.settings.window_state()
        if geometry is not None:
            self.restoreGeometry(geometry)
        else:
            free = QGuiApplication.primaryScreen().availableGeometry() if QGuiApplication.primaryScreen() else None
            self.resize(min(1600, free.width()) if free else 1600, min(950, free.height()) if free else 950)
        if layout is not None and self.restoreState(layout, LAYOUT_VERSION):
            self.docks["review"].hide()  # shown by review mode only

    def reset_layout(self) -> None:
        """View > Reset layout: every panel back in its first place, all shown (review's only in review mode)."""
        self.restoreState(self._default_layout, LAYOUT_VERSION)
        for name, dock in self.docks.items():
            dock.setFloating(False)
            dock.setVisible(name != "review")
        self._layout_before_review = None
        if self.reviewing.active:
            self._review_toggled(True)

    def screenshot(self) -> QImage:
        """The whole window, 3D views included (grabbed from their render windows)."""
        image = self.grab().toImage()
        painter = QPainter(image)
        for view in self.drawing.views:
            pixels = np.ascontiguousarray(view.plotter.screenshot(return_img=True))
            frame = QImage(pixels.data, pixels.shape[1], pixels.shape[0], pixels.strides[0], QImage.Format.Format_RGB888)
            painter.drawImage(view.plotter.mapTo(self, QPoint(0, 0)), frame.scaled(view.plotter.size()))
        painter.end()
        return image

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802
        self.description_panel.commit_text()
        self.settings.set_geometry(self.saveGeometry())
        self.settings.set_window_state(self._layout_before_review or self.saveState(LAYOUT_VERSION))
        self.cameras.save_all()
        self.settings.sync()  # the view state waits in memory for a moment (see AppSettings.set_state)
        self.close_views()
        super().closeEvent(event)

    def close_views(self) -> None:
        """Stop the loader, fit and review threads and release the three renderers (idempotent)."""
        self.live.shutdown()
        if getattr(self, "watch_timer", None) is not None:
            self.watch_timer.stop()
        if self.session.watcher is not None:
            self.session.watcher.close()
        self.reviewing.generation += 1  # drop what a running metrics job brings
        self.runner.wait()
        if self._loader_thread.isRunning():
            self._loader_thread.quit()
            self._loader_thread.wait(10_000)
        for view in self.drawing.views:
            view.close_plotter()
