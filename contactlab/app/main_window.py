"""The ContactLab workspace window: image, two pick views, scene view, panels.

The window wires views to the :class:`~contactlab.app.controller.AnnotationController`
and redraws from its state; it holds no annotation of its own. The open
item, pair, level, mode, camera preset and each 3D view's exact camera
(:mod:`~contactlab.app.camera_memory`) are kept in QSettings per project,
so reopening a project shows exactly where the annotator left.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from PySide6.QtCore import QPoint, QSettings, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QActionGroup, QCloseEvent, QImage, QPainter
from PySide6.QtWidgets import (
    QCheckBox, QComboBox, QHBoxLayout, QLabel, QMainWindow, QMessageBox, QProgressBar, QSlider, QSplitter, QToolBar,
    QVBoxLayout, QWidget,
)

from contactlab.app.camera_memory import CameraMemory
from contactlab.app.controller import AnnotationController
from contactlab.app.fitting import FitCoordinator, FitPanel
from contactlab.app.loader import BodyLoader, cached_neutral_mesh, thread_for
from contactlab.app.painting import BodyPainter, correspondence_color
from contactlab.app.review import ReviewCoordinator, ReviewPanel
from contactlab.app.suggest import SuggestionCoordinator
from contactlab.app.panels import CorrespondencesPanel, DescriptionPanel, ItemsPanel, PersonsPanel
from contactlab.app.shortcuts import ShortcutDialog, apply_shortcut
from contactlab.app.views import CAMERA_PRESETS, ImageView, MeshView, PersonOverlay, PickView, SceneView
from contactlab.app.views.image_view import rasterize_meshes
from contactlab.app.workspace import (
    PERSON_COLORS, ROLE_COLORS, ItemData, ProjectPairStore, camera_matrix, load_item, shown_fit,
    posed_bodies, project_to_image,
)
from contactlab.io.store import Project

LEVELS = ("75", "37", "17", "9")
CAMERA_TO_VIEW = np.diag([1.0, -1.0, -1.0])  # OpenCV camera frame (y down) -> view frame (y up)
NEUTRAL_OFFSET = np.array([0.45, 0.0, 0.0])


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

    def __init__(self, project: Project, settings: QSettings | None = None, *, quiet: bool = False,
                 review: bool = False) -> None:
        super().__init__()
        self.project = project
        self._review_on_start = review
        self.scene_color_override: tuple[np.ndarray, np.ndarray] | None = None  # review's heat map
        self.quiet = quiet  # no modal dialogs (screenshots, tests)
        self.settings = settings or QSettings("ContactLab", "ContactLab")
        self._state_key = "projects/" + hashlib.sha1(str(Path(project.folder).resolve()).encode()).hexdigest()[:16]
        self.model = self.scheme = None
        self.painter_a = self.painter_b = None
        self.neutral = self.faces = None
        self._shown_pending: int | None = None  # item_shown waits for the body model
        self.item: ItemData | None = None
        self.level = str(self._state("level", "75"))
        self.bodies: dict[int, np.ndarray] = {}
        self._box_clicks: list[int] = []
        self._bodies_key: tuple | None = None
        self._links_key: tuple | None = None
        self.controller = AnnotationController(ProjectPairStore(project), parent=self)
        self.controller.set_pair_switch_hook(self._open_pair_anywhere)
        self.setWindowTitle(f"ContactLab - {project.folder}")
        self._build_views()
        self._build_panels()
        self._build_actions()
        self._build_status_bar()
        self._connect()
        self.cameras = CameraMemory(self.settings, self._state_key,
                                    {"pick_a": self.pick_a, "pick_b": self.pick_b, "scene": self.scene_view})
        self._cameras_to_restore = list(self.cameras.views)
        self.review = ReviewCoordinator(self, self.review_panel)  # after _connect: redraws after the window's own
        self.suggestions = SuggestionCoordinator(self)
        self.review_panel.hide()
        self.controller.set_mode(str(self._state("mode", "facet")))
        self._restore_geometry()
        self._start_loading()

    # ------------------------------------------------------------------ layout
    def _build_views(self) -> None:
        self.image_view = ImageView()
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
        self.splitter.addWidget(self.image_view)
        self.splitter.addWidget(right)
        self.splitter.setSizes([560, 700])
        self.inner_splitters = (picks, right)

    def _build_panels(self) -> None:
        self.items_panel = ItemsPanel()
        self.persons_panel = PersonsPanel()
        self.corr_panel = CorrespondencesPanel()
        self.description_panel = DescriptionPanel()
        self.fit_panel = FitPanel()
        self.fitting = FitCoordinator(self, self.fit_panel)
        self.review_panel = ReviewPanel()
        side = QSplitter(Qt.Orientation.Vertical)
        for panel in (self.items_panel, self.persons_panel, self.corr_panel, self.description_panel, self.fit_panel,
                      self.review_panel):
            side.addWidget(panel)
        side.setSizes([200, 110, 180, 170, 240, 360])
        self.side_splitter = side
        self.splitter.addWidget(side)
        self.splitter.setSizes([560, 700, 330])
        self.setCentralWidget(self.splitter)

    def _build_actions(self) -> None:
        self.actions: dict[str, QAction] = {}
        item_menu = self.menuBar().addMenu("&Item")
        edit_menu = self.menuBar().addMenu("&Edit")
        mode_menu = self.menuBar().addMenu("&Mode")
        fit_menu = self.menuBar().addMenu("F&it")
        review_menu = self.menuBar().addMenu("Re&view")
        view_menu = self.menuBar().addMenu("&View")
        self._action(item_menu, "previous_item", "&Previous item", lambda: self.step_item(-1))
        self._action(item_menu, "next_item", "&Next item", lambda: self.step_item(1))
        self._action(item_menu, "submit_next", "&Submit and next", self.submit_and_next)
        self._action(item_menu, "next_pair", "Next &pair", self.step_pair)
        item_menu.addSeparator()
        self._action(item_menu, "import", "&Import...", self.open_import_dialog)
        self._action(item_menu, "export", "&Export...", self.open_export_dialog)
        undo = self._action(edit_menu, "undo", "&Undo", self.controller.undo_stack.undo)
        redo = self._action(edit_menu, "redo", "&Redo", self.controller.undo_stack.redo)
        self.controller.undo_stack.canUndoChanged.connect(undo.setEnabled)
        self.controller.undo_stack.canRedoChanged.connect(redo.setEnabled)
        undo.setEnabled(False)
        redo.setEnabled(False)
        self._action(edit_menu, "delete", "&Delete correspondence", self.controller.delete_correspondence)
        self._action(edit_menu, "deselect", "Cancel pick / deselect", self.controller.cancel)
        self._action(edit_menu, "mirror", "&Mirror left-right", self.controller.mirror)
        self._action(edit_menu, "swap", "S&wap persons A and B", self.controller.swap)
        edit_menu.addSeparator()
        for value, name in ((0, "no contact"), (1, "uncertain"), (2, "contact")):
            self._action(edit_menu, f"class_{value}", f"Class {value}: {name}",
                         lambda v=value: self.controller.set_contact_class(v))
        edit_menu.addSeparator()
        edit_menu.addAction("Shortcuts...", self._edit_shortcuts)
        modes = QActionGroup(self)
        for mode in ("region", "facet"):
            action = self._action(mode_menu, f"{mode}_mode", f"{mode.capitalize()} mode",
                                  lambda m=mode: self.controller.set_mode(m))
            action.setCheckable(True)
            modes.addAction(action)
        self._build_fit_actions(fit_menu)
        self._build_review_actions(review_menu)
        for name in CAMERA_PRESETS:
            view_menu.addAction(f"Camera: {name}", lambda n=name: self.set_camera_preset(n))
        view_menu.addAction("Reset views", self.reset_views)
        self._build_toolbar()

    def _build_fit_actions(self, menu) -> None:
        f = self.fitting
        self._action(menu, "refit", "&Refit", f.refit)
        live = self._action(menu, "live_fit", "&Live re-fitting", lambda: f.set_live(self.actions["live_fit"].isChecked()))
        live.setCheckable(True)
        self._action(menu, "cancel_fit", "&Cancel fit", f.cancel)
        self._action(menu, "keep_fit", "&Keep fit", f.keep)
        self._action(menu, "revert_fit", "Re&vert fit", f.revert)
        menu.addSeparator()
        self._action(menu, "suggest_contacts", "Su&ggest contacts", lambda: self.suggestions.suggest())
        self._action(menu, "suggestion_accept", "Accept suggestion", lambda: self.suggestions.accept())
        self._action(menu, "suggestion_dismiss", "Dismiss suggestion", lambda: self.suggestions.dismiss())

    def _build_review_actions(self, menu) -> None:
        mode = self._action(menu, "review_mode", "&Review mode", lambda: self.set_review_mode(self.actions["review_mode"].isChecked()))
        mode.setCheckable(True)
        for key, name, text in (("accept", "review_accept", "&Accept"), ("send_back", "review_send_back", "&Send back"),
                                ("reject", "review_reject", "Re&ject")):
            self._action(menu, name, text, lambda k=key: self.review.decide(k, self.review_panel.comment.text()))

    def open_import_dialog(self):
        """The import dialog (non-modal): ``contactlab import`` in a thread; the item list refreshes after."""
        from contactlab.app.import_dialog import ImportDialog

        self.import_dialog = ImportDialog(Path(self.project.folder), self)
        self.import_dialog.finished_import.connect(lambda _stats, _missing: self._imported())
        self.import_dialog.show()
        return self.import_dialog

    def _imported(self) -> None:
        """New items arrived: list them; open the first one if nothing was open."""
        if self.item is None and self.painter_a is not None:
            self._open_initial_item()
        else:
            self._refresh_items()

    def open_export_dialog(self):
        """The export dialog (non-modal); the same files as ``contactlab export``."""
        from contactlab.app.export_dialog import ExportDialog

        self.export_dialog = ExportDialog(Path(self.project.folder), self)
        self.export_dialog.show()
        return self.export_dialog

    def set_review_mode(self, on: bool) -> None:
        """Show the review panel, heat map and reprojection errors (or go back to annotating)."""
        self.review.set_active(on)

    def _action(self, menu, name: str, text: str, slot) -> QAction:
        action = QAction(text, self)
        action.triggered.connect(lambda _checked=False: slot())
        apply_shortcut(action, name, self.settings)
        menu.addAction(action)
        self.addAction(action)
        self.actions[name] = action
        return action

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
        self.level_box.setCurrentText(self.level)
        self.level_box.setToolTip("Displayed region level (75, 37, 17 or 9 regions)")
        bar.addWidget(self.level_box)
        bar.addSeparator()
        for name in CAMERA_PRESETS:
            bar.addAction(name, lambda n=name: self.set_camera_preset(n)).setToolTip(f"Look from the {name}")
        bar.addAction("reset", self.reset_views).setToolTip("Reset every 3D view")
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
        self.mode_label, self.hover_label = QLabel(), QLabel()
        self.progress = QProgressBar()
        self.progress.setRange(0, 0)
        self.progress.setMaximumWidth(160)
        bar = self.statusBar()
        bar.addPermanentWidget(self.hover_label)
        bar.addPermanentWidget(self.mode_label)
        bar.addPermanentWidget(self.progress)

    def _connect(self) -> None:
        c = self.controller
        c.changed.connect(self.refresh_annotation)
        c.pending_changed.connect(self.refresh_marks)
        c.mode_changed.connect(self._mode_changed)
        self.pick_a.picked.connect(lambda f, v, r: c.pick("a", f, v, r))
        self.pick_b.picked.connect(lambda f, v, r: c.pick("b", f, v, r))
        self.pick_a.ctrl_clicked.connect(lambda f: self.select_at("a", f))
        self.pick_b.ctrl_clicked.connect(lambda f: self.select_at("b", f))
        self.pick_a.hovered.connect(lambda r: self._hovered("A", r))
        self.pick_b.hovered.connect(lambda r: self._hovered("B", r))
        self.image_view.person_clicked.connect(self.box_clicked)
        self.items_panel.item_chosen.connect(self.open_item)
        self.items_panel.filter.currentTextChanged.connect(lambda _t: self._refresh_items())
        self.persons_panel.pair_chosen.connect(self.open_pair)
        self.persons_panel.swap_requested.connect(c.swap)
        self.corr_panel.selected.connect(lambda row: c.select(None if row < 0 else row))
        self.corr_panel.delete_requested.connect(c.delete_correspondence)
        self.description_panel.class_chosen.connect(c.set_contact_class)
        self.description_panel.description_edited.connect(c.set_description)
        self.description_panel.comment_edited.connect(c.set_comment)
        self.level_box.currentTextChanged.connect(self.set_level)
        self.link_box.toggled.connect(self._link_cameras)
        self.opacity_a.valueChanged.connect(lambda v: self.scene_view.set_opacity(0, v / 100))
        self.opacity_b.valueChanged.connect(lambda v: self.scene_view.set_opacity(1, v / 100))
        self.overlay_box.currentTextChanged.connect(lambda _t: self.refresh_overlay())
        self.overlay_opacity.valueChanged.connect(lambda v: self.image_view.set_overlay_opacity(v / 100))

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
        if cached is not None and self.painter_a is None:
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
        self.model = model
        self.fitting.model_ready(model)
        if self.painter_a is None:
            self._mesh_ready(model.neutral_vertices(), model.faces, scheme)
        else:
            self._show_fits()
        self.statusBar().showMessage("Ready", 3000)
        if self._shown_pending is not None:
            item_id, self._shown_pending = self._shown_pending, None
            self._restore_cameras("scene")
            self.item_shown.emit(item_id)

    def _mesh_ready(self, neutral: np.ndarray, faces: np.ndarray, scheme) -> None:
        """Set up the pick views and painters on the neutral mesh, then open the first item."""
        self.scheme = scheme
        self.controller.mirror_scheme = scheme
        self.neutral, self.faces = neutral, faces
        self.painter_a = BodyPainter(scheme, neutral, faces)
        self.painter_b = self.painter_a
        for view in (self.pick_a, self.pick_b):
            view.set_body(neutral, faces, scheme.face_region, self.painter_a.colors(self.level, "a", ()))
        self.scene_view.set_bodies([(neutral - NEUTRAL_OFFSET, faces, self.painter_a.colors(self.level, "a", ())),
                                    (neutral + NEUTRAL_OFFSET, faces, self.painter_a.colors(self.level, "b", ()))])
        self.set_camera_preset(str(self._state("preset", "front")))
        if self._review_on_start:
            self.set_review_mode(True)  # drawn once the first item opens
        self._open_initial_item()

    def _show_fits(self) -> None:
        """The model has loaded after the item was shown: pose the open pair's stored fit."""
        self._load_bodies(self.controller.pair_key)
        self._bodies_key = self._links_key = None
        self.refresh_annotation()
        if self.bodies:
            self.scene_view.reset_camera()
        if self.review.active:
            self.review.refresh()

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

    def _open_initial_item(self) -> None:
        items = self.project.items()
        if not items:
            self.statusBar().showMessage("The project has no items: import some with Item > Import... or `contactlab import`")
            self._refresh_items()
            self._emit_shown(-1)
            return
        saved = self._state("item", None)
        if self.review.active:
            from contactlab.app.review_data import items_to_review

            items = items_to_review(self.project) or items
            saved = None
        ids = {i.id for i in items}
        item_id = int(saved) if saved is not None and int(saved) in ids else items[0].id
        pair = self._state("pair", None)
        self.open_item(item_id, None if pair is None else int(pair))

    # ------------------------------------------------------------------ items and pairs
    def open_item(self, item_id: int, pair_id: int | None = None) -> None:
        """Show item ``item_id`` and edit ``pair_id`` (default: its first pair)."""
        self.description_panel.commit_text()
        self.item = load_item(self.project, item_id)
        self.image_view.set_image(self.item.image)
        self._box_clicks = []
        pair_ids = [p.id for p in self.item.pairs]
        self._set_state("item", item_id)
        self.open_pair(pair_id if pair_id in pair_ids else (pair_ids[0] if pair_ids else None))
        self._refresh_items()
        self._emit_shown(item_id)

    def open_pair(self, pair_id: int | None) -> None:
        if pair_id is not None and self.controller.pair_key != pair_id:
            self.description_panel.commit_text()
        self._set_state("pair", pair_id)
        self._bodies_key = None
        self._load_bodies(pair_id)
        self.controller.open_pair(pair_id)
        self.scene_view.reset_camera()

    def _open_pair_anywhere(self, pair_id: int) -> None:
        """Undo/redo touched another pair: show it first."""
        item_id = self.project.pair(pair_id).item_id
        if self.item is None or self.item.item.id != item_id:
            self.open_item(item_id, pair_id)
        else:
            self.open_pair(pair_id)

    def step_item(self, step: int) -> None:
        from contactlab.app.review_data import items_to_review

        items = (items_to_review(self.project) if self.review.active else None) or self.items_panel.shown_items \
            or self.project.items()
        if not items or self.item is None:
            return
        ids = [i.id for i in items]
        here = ids.index(self.item.item.id) if self.item.item.id in ids else -1
        self.open_item(ids[(here + step) % len(ids)])

    def step_pair(self) -> None:
        if self.item is None or not self.item.pairs:
            return
        ids = [p.id for p in self.item.pairs]
        here = ids.index(self.controller.pair_key) if self.controller.pair_key in ids else -1
        self.open_pair(ids[(here + 1) % len(ids)])

    def submit_and_next(self) -> None:
        """Mark the item annotated and open the next one."""
        if self.item is None:
            return
        self.description_panel.commit_text()
        self.project.set_item_status(self.item.item.id, "annotated")
        self.step_item(1)

    def box_clicked(self, index: int) -> None:
        """Two clicks on persons' boxes make them persons A and B (a new pair if needed)."""
        if self.item is None:
            return
        idx = self.item.persons[index].idx
        self._box_clicks = (self._box_clicks + [idx])[-2:]
        if len(self._box_clicks) < 2 or self._box_clicks[0] == self._box_clicks[1]:
            self.statusBar().showMessage(f"Person #{idx} chosen as A; click person B's box", 4000)
            self._box_clicks = [idx]
            return
        person_a, person_b = self._box_clicks
        self._box_clicks = []
        pair = self.item.pair_of(person_a, person_b)
        pair_id = pair.id if pair is not None else self._new_pair(person_a, person_b)
        self.open_item(self.item.item.id, pair_id)

    def _new_pair(self, person_a: int, person_b: int) -> int:
        from contactlab.annotate.signature import PairAnnotation

        return self.project.add_pair(self.item.item.id, PairAnnotation(person_a, person_b))

    # ------------------------------------------------------------------ drawing
    def _load_bodies(self, pair_id: int | None) -> None:
        """Posed vertices of the pair's current fit (view frame), or none."""
        self.bodies = {}
        if pair_id is None or self.model is None:
            return
        fit = shown_fit(self.project, pair_id)
        if fit is not None:
            self.bodies = posed_bodies(self.model, fit)

    def _pair_vertices(self) -> tuple[np.ndarray, np.ndarray] | None:
        ann = self.controller.annotation
        if ann is None or ann.person_a not in self.bodies or ann.person_b not in self.bodies:
            return None
        return self.bodies[ann.person_a], self.bodies[ann.person_b]

    def refresh_annotation(self) -> None:
        """Redraw everything that shows the pair's annotation."""
        ann = self.controller.annotation
        names = self.scheme.names if self.scheme is not None else [str(i) for i in range(75)]
        self.corr_panel.set_correspondences(ann.correspondences if ann else (), names, self.controller.selected)
        self.description_panel.set_annotation(ann)
        roles = {ann.person_a: "A", ann.person_b: "B"} if ann else {}
        if self.item is not None:
            self.item.pairs = self.project.pairs(self.item.item.id)
            self.persons_panel.set_state(self.item.persons, self.item.pairs, self.controller.pair_key, roles)
            self._draw_persons(roles)
        self.title_a.setText(f"Person A (#{ann.person_a})" if ann else "Person A")
        self.title_b.setText(f"Person B (#{ann.person_b})" if ann else "Person B")
        bodies_key = (self.controller.pair_key, ann.person_a, ann.person_b) if ann else None
        if bodies_key != self._bodies_key:  # posed bodies and overlay change with the pair and its roles
            self._bodies_key = bodies_key
            self._update_scene_bodies()
            self.refresh_overlay()
        self.refresh_marks()

    def _draw_persons(self, roles: dict[int, str]) -> None:
        overlays = []
        for k, person in enumerate(self.item.persons):
            role = roles.get(person.idx, "")
            color = ROLE_COLORS[role] if role else PERSON_COLORS[(k + 2) % len(PERSON_COLORS)]
            keypoints = None if person.keypoints is None else np.asarray(person.keypoints, dtype=float)
            box = person.box or self._box_from_keypoints(keypoints)
            if box is not None:
                overlays.append(PersonOverlay(tuple(box), keypoints, person.layout or "coco17", color, role))
        self.image_view.set_persons(overlays)

    @staticmethod
    def _box_from_keypoints(keypoints: np.ndarray | None):
        if keypoints is None or not len(keypoints):
            return None
        return (*keypoints[:, :2].min(axis=0), *keypoints[:, :2].max(axis=0))

    def _update_scene_bodies(self) -> None:
        if self.painter_a is None:
            return
        posed = self._pair_vertices()
        if posed is None:
            posed = (self.neutral - NEUTRAL_OFFSET, self.neutral + NEUTRAL_OFFSET)
        else:
            posed = tuple(v @ CAMERA_TO_VIEW.T for v in posed)
        for index, vertices in enumerate(posed):
            self.scene_view.set_vertices(index, vertices)

    def refresh_marks(self) -> None:
        """Recolour the three 3D views (selection, pending pick, correspondences)."""
        if self.painter_a is None:
            return
        c = self.controller
        corrs = c.annotation.correspondences if c.annotation else ()
        coarse = self.scheme.levels[self.level].fine_to_coarse
        colors = {}
        for side, view, painter in (("a", self.pick_a, self.painter_a), ("b", self.pick_b, self.painter_b)):
            pending = c.pending[side]
            selected = None if pending is None else int(coarse[pending.region])
            colors[side] = painter.colors(self.level, side, corrs, selected,
                                          None if pending is None else (pending.face, pending.region), c.selected)
            view.set_face_colors(colors[side])
        scene = self.scene_color_override or (colors["a"], colors["b"])
        self.scene_view.set_face_colors(0, scene[0])
        self.scene_view.set_face_colors(1, scene[1])
        self._draw_links(corrs)
        self._show_mode()

    def _draw_links(self, corrs) -> None:
        verts = [self.scene_view.body_vertices(0), self.scene_view.body_vertices(1)]
        key = (corrs, self._bodies_key)
        if key == self._links_key:
            return
        self._links_key = key
        if verts[0] is None or not corrs:
            self.scene_view.set_links(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
            return
        starts = np.array([self.painter_a.anchor(c.face_a, c.region_a, verts[0]) for c in corrs])
        ends = np.array([self.painter_b.anchor(c.face_b, c.region_b, verts[1]) for c in corrs])
        colors = np.array([correspondence_color(i) for i in range(len(corrs))], dtype=np.uint8)
        self.scene_view.set_links(starts, ends, colors)

    def show_fit_vertices(self, vertices: np.ndarray, overlay_faces: np.ndarray | None = None) -> None:
        """Draw the open pair posed by (2, V, 3) camera-frame ``vertices`` (a fit in progress or proposed);
        ``overlay_faces`` (e.g. a proxy's, over full-mesh vertices) makes a cheaper overlay while a fit runs."""
        ann = self.controller.annotation
        if ann is None or self.model is None:
            return
        self.bodies = dict(self.bodies)
        self.bodies[ann.person_a], self.bodies[ann.person_b] = vertices[0], vertices[1]
        self._update_scene_bodies()
        self._links_key = None
        self._draw_links(ann.correspondences)
        self.refresh_overlay(overlay_faces)

    def reload_fit(self) -> None:
        """Draw the pair's stored current fit again (after a cancel, keep or revert)."""
        self._load_bodies(self.controller.pair_key)
        self._update_scene_bodies()
        self._links_key = None
        self._draw_links(self.controller.annotation.correspondences if self.controller.annotation else ())
        self.refresh_overlay()

    def refresh_overlay(self, faces: np.ndarray | None = None) -> None:
        """Project the pair's fitted meshes over the image (silhouette or wireframe), with ``faces``
        instead of the model's when given."""
        style = self.overlay_box.currentText()
        posed = self._pair_vertices()  # None until the model has loaded: camera_matrix imports torch
        intrinsics = None if style == "off" or posed is None or self.item is None or self.item.image is None \
            else camera_matrix(self.item.item, self.item.image.shape)
        if intrinsics is None:
            self.image_view.set_overlay(None)
            return
        faces = self.model.faces if faces is None else faces
        meshes = [(project_to_image(intrinsics, v), faces, ROLE_COLORS[r]) for v, r in zip(posed, "AB")]
        self.image_view.set_overlay(rasterize_meshes(self.item.image.shape[:2], meshes, style))

    def _refresh_items(self) -> None:
        self.items_panel.set_items(self.project.items(), None if self.item is None else self.item.item.id)

    # ------------------------------------------------------------------ view state
    def set_level(self, level: str) -> None:
        self.level = level
        self._set_state("level", level)
        self.refresh_annotation()

    def set_camera_preset(self, name: str) -> None:
        self._set_state("preset", name)
        for view in (self.pick_a, self.pick_b, self.scene_view):
            view.set_camera_preset(name)

    def reset_views(self) -> None:
        for view in (self.pick_a, self.pick_b, self.scene_view):
            view.reset_camera()
        self.image_view.fit_image()

    def _link_cameras(self, linked: bool) -> None:
        if linked:
            self.pick_a.link_camera(self.pick_b)
        else:
            self.pick_a.unlink_cameras()

    def select_at(self, side: str, face: int) -> None:
        """Ctrl+click: select the newest correspondence drawn on ``face`` (then picks edit it)."""
        ann = self.controller.annotation
        if ann is None or self.painter_a is None:
            return
        for index in reversed(range(len(ann.correspondences))):
            corr = ann.correspondences[index]
            own_face, region = (corr.face_a, corr.region_a) if side == "a" else (corr.face_b, corr.region_b)
            if face in self.painter_a.patch(own_face, region):
                self.controller.select(index)
                self.corr_panel.set_correspondences(ann.correspondences, self.scheme.names, index)
                return

    def _mode_changed(self, mode: str) -> None:
        self._set_state("mode", mode)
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

    def _edit_shortcuts(self) -> None:
        if ShortcutDialog(self.actions, self.settings, self).exec():
            for name, action in self.actions.items():
                apply_shortcut(action, name, self.settings)

    # ------------------------------------------------------------------ settings
    def _state(self, key: str, default):
        return self.settings.value(f"{self._state_key}/{key}", default)

    def _set_state(self, key: str, value) -> None:
        if value is None:
            self.settings.remove(f"{self._state_key}/{key}")
        else:
            self.settings.setValue(f"{self._state_key}/{key}", value)
        self.settings.sync()

    def _restore_geometry(self) -> None:
        geometry = self.settings.value("window/geometry")
        if geometry is not None:
            self.restoreGeometry(geometry)
        else:
            self.resize(1600, 950)

    # ------------------------------------------------------------------ output
    def screenshot(self) -> QImage:
        """The whole window, 3D views included (grabbed from their render windows)."""
        image = self.grab().toImage()
        painter = QPainter(image)
        for view in (self.pick_a, self.pick_b, self.scene_view):
            pixels = np.ascontiguousarray(view.plotter.screenshot(return_img=True))
            frame = QImage(pixels.data, pixels.shape[1], pixels.shape[0], pixels.strides[0], QImage.Format.Format_RGB888)
            painter.drawImage(view.plotter.mapTo(self, QPoint(0, 0)), frame.scaled(view.plotter.size()))
        painter.end()
        return image

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802
        self.description_panel.commit_text()
        self.settings.setValue("window/geometry", self.saveGeometry())
        self.settings.sync()
        self.cameras.save_all()
        self.close_views()
        super().closeEvent(event)

    def close_views(self) -> None:
        """Stop the loader and fit threads and release the three renderers (idempotent)."""
        self.fitting.shutdown()
        self.review.shutdown()
        if self._loader_thread.isRunning():
            self._loader_thread.quit()
            self._loader_thread.wait(10_000)
        for view in (self.pick_a, self.pick_b, self.scene_view):
            view.close_plotter()
