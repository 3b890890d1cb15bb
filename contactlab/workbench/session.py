"""The open project as the annotator walks it (no Qt): item, pair, posed bodies, navigation.

:class:`Session` owns the :class:`~contactlab.workbench.editor.Editor` of the
open pair and its :class:`~contactlab.workbench.history.History`, the body
model once it has loaded, the open item (:class:`ItemData`: image, persons,
pairs), the posed bodies of the open pair's shown fit (the current fit, else
the reference bodies; :func:`shown_fit`), and what the scene shows instead
while a fit runs or is reviewed (:meth:`Session.show_vertices`).
:class:`Suggestions` proposes contacts from the shown bodies.

Events: ``item_loaded(item_id)`` (read, its pair not open yet), ``item_opened(item_id)``,
``pair_opened(pair_id)``, ``items_changed()``
(statuses or the list), ``bodies_changed(frame)`` (what the scene should show),
``message(text, ms)`` (a status line), ``leaving()`` (before another pair or
item opens: the window commits typed text), ``persons_changed()`` (the open
item's persons or pairs were edited, undone or redone; its image stays).
:attr:`Session.persons` edits them (:class:`~contactlab.workbench.persons.PersonEdits`).

Teams (:mod:`contactlab.io.store.team`): the session edits as :attr:`Session.user`
(``--user``, Settings; :meth:`Session.set_user`), lists the user's assigned
items unless asked for all (:attr:`Session.item_scope`), and
:meth:`Session.poll_changes` reads the edits others made since the last call
(a :class:`~contactlab.io.store.watch.ChangeWatcher`) and redraws what they
touched: the open pair (``editor.changed``), the open item's persons and
pairs (``item_refreshed(item_id)``), the list (``items_changed``);
``changed_elsewhere(item_ids, pair_ids)`` says what changed,
``user_changed(name)`` who edits now.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np

from contactlab.io.store import Fit, Item, Pair, Person, Project, team
from contactlab.workbench.editor import Editor, PickedPoint
from contactlab.workbench.events import Event
from contactlab.workbench.history import History
from contactlab.workbench.persons import PersonEdits


POSED_KEPT = 256  # posed fits kept: a played span poses each frame's fit once


@dataclasses.dataclass
class ItemData:
    """One item as shown: its image (H, W, 3 uint8 or None), persons and pairs."""

    item: Item
    image: np.ndarray | None
    persons: list[Person]
    pairs: list[Pair]

    def person(self, idx: int) -> Person | None:
        return next((p for p in self.persons if p.idx == idx), None)

    def pair_of(self, person_a: int, person_b: int) -> Pair | None:
        """The stored pair made of these two persons, in either order."""
        wanted = {person_a, person_b}
        return next((p for p in self.pairs if {p.annotation.person_a, p.annotation.person_b} == wanted), None)


ITEM_SCOPES = ("my items", "all items")


def load_image(path) -> np.ndarray | None:
    from PIL import Image

    if path is None or not path.is_file():
        return None
    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"))


def load_item(project: Project, item_id: int) -> ItemData:
    item = project.item(item_id)
    return ItemData(item, load_image(project.image_path(item)), project.persons(item_id), project.pairs(item_id))


def shown_fit(project: Project, pair_id: int, frame: int | None = None) -> Fit | None:
    """The bodies the window shows for a pair (at a video's ``frame``): its current fit, else its reference
    bodies."""
    return project.current_fit(pair_id, frame) or project.reference_fit(pair_id, frame)


def shown_frame_fits(project: Project, pair_id: int, count: int) -> dict[int, Fit]:
    """:func:`shown_fit` of each of a video's ``count`` frames that has one (two reads, not one a frame)."""
    from contactlab.io.store import current_frame_fits, fit_frame

    current = current_frame_fits(project.fits(pair_id, "fit"))
    references = {fit_frame(f): f for f in project.fits(pair_id, "reference") if f.body_model == project.body_model}
    shown = {frame: current.get(frame) or references.get(frame) for frame in range(count)}
    return {frame: fit for frame, fit in shown.items() if fit is not None}


def posed_bodies(model, fit: Fit) -> dict[int, np.ndarray]:
    """Vertices (V, 3) of each person of ``fit``, keyed by person id in the image."""
    from contactlab.body.posing import posed_fit  # imported late: the window shows before torch has loaded

    return posed_fit(model, fit.params, source=f"fit {fit.id}")


def camera_matrix(item: Item, image_shape: tuple[int, ...] | None = None) -> np.ndarray | None:
    """The item's 3x3 intrinsics (:func:`contactlab.fit.camera.item_camera`), None when the size is unknown."""
    from contactlab.errors import ContactLabError
    from contactlab.fit.camera import item_camera

    size = None if image_shape is None else (image_shape[1], image_shape[0])
    try:
        return item_camera(item, size).matrix
    except ContactLabError:
        return None


def project_to_image(intrinsics: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(V, 2) pixels of camera-frame vertices (OpenCV: x right, y down, z forward)."""
    depth = np.clip(vertices[:, 2:3], 1e-6, None)
    return (vertices @ intrinsics.T)[:, :2] / depth


class Session:
    """See the module docstring."""

    def __init__(self, project: Project) -> None:
        self.project = project
        self.history = History(project)
        self.editor = Editor(project, self.history)
        self.model = None
        self.scheme = None
        self.item: ItemData | None = None
        self.frame: int | None = None  # the video frame shown (None: a still image); see workbench.timeline
        self.playing = False  # the video plays (workbench.timeline): review mode measures the frame at the pause
        self._posed: dict[int, dict[int, np.ndarray]] = {}  # fit id -> posed bodies (playback poses each once)
        self._posed_lock = threading.Lock()  # the timeline poses a video's fits ahead in a thread
        self.bodies: dict[int, np.ndarray] = {}  # posed shown fit of the open pair, camera frame
        self.shown: np.ndarray | None = None  # (2, V, 3) drawn instead (a fit running, a candidate, a review)
        self.overlay_faces: np.ndarray | None = None  # cheaper faces for the image overlay of ``shown``
        self.overlay_due = True  # False: the image overlay may lag behind ``shown`` (a running fit's step)
        self.item_filter = "all"
        self.queue = None  # a callable giving the items to walk instead of the list (review mode)
        self._box_clicks: list[int] = []
        self.item_opened, self.pair_opened, self.items_changed = Event(), Event(), Event()
        self.bodies_changed, self.message, self.leaving = Event(), Event(), Event()
        self.model_loaded, self.item_loaded = Event(), Event()
        self.item_scope = "my items"
        self.watcher = None  # a ChangeWatcher, made by the first poll_changes()
        self.changed_elsewhere, self.item_refreshed, self.user_changed = Event(), Event(), Event()
        self.model_loaded, self.item_loaded, self.persons_changed = Event(), Event(), Event()
        self.persons = PersonEdits(self)
        self.selected_person: int | None = None  # the person whose box was clicked last (its id in the image)
        self.selected_keypoint: tuple[int, int] | None = None  # (person id, joint) clicked or dragged last
        self.editor.item_changed.connect(self._item_step_undone)

    # -- model -------------------------------------------------------------------
    def set_scheme(self, scheme) -> None:
        self.scheme = scheme
        self.editor.mirror_scheme = scheme

    def set_model(self, model, scheme=None) -> None:
        """The body model has loaded: pose the open pair's shown fit."""
        self.model = model
        if scheme is not None:
            self.set_scheme(scheme)
        self._load_bodies()
        self.model_loaded.emit(model)

    # -- items and pairs -------------------------------------------------------------
    @property
    def pair_key(self) -> int | None:
        return self.editor.pair_key

    def listed_items(self) -> list[Item]:
        """The items of :attr:`item_scope` passing the status filter, in order."""
        return [i for i in self.scoped_items() if self.item_filter in ("all", i.status)]

    def scoped_items(self) -> list[Item]:
        """``my items``: those assigned to the user (:func:`~contactlab.io.store.team.my_items`); every item for
        ``all items``, in review mode, and for someone with nothing assigned (a reviewer, the lead)."""
        if self.item_scope == "all items" or self.queue is not None or not team.has_assignments(self.project, self.user):
            return self.project.items()
        return team.my_items(self.project, self.user)

    def set_item_scope(self, scope: str) -> None:
        if scope not in ITEM_SCOPES:
            raise ValueError(f"unknown item scope {scope!r}")
        self.item_scope = scope
        self.items_changed.emit()

    def set_item_filter(self, status: str) -> None:
        self.item_filter = status
        self.items_changed.emit()

    def open_item(self, item_id: int, pair_id: int | None = None) -> None:
        """Show item ``item_id`` and edit ``pair_id`` (default: its first pair)."""
        self.leaving.emit()
        self.item = load_item(self.project, item_id)
        self.history.item_id = item_id
        self.item_loaded.emit(item_id)
        self._box_clicks = []
        self.selected_person = self.selected_keypoint = None
        pair_ids = [p.id for p in self.item.pairs]
        self.open_pair(pair_id if pair_id in pair_ids else (pair_ids[0] if pair_ids else None), _left=True)
        self.items_changed.emit()
        self.item_opened.emit(item_id)

    def missing_image_text(self) -> str | None:
        """What to say when the open item's image cannot be shown (None when it is shown)."""
        if self.item is None or self.item.image is not None:
            return None
        path = self.project.image_path(self.item.item)
        return f"image not found: {path}" if path is not None else "the item has no image"

    def credit_text(self) -> str | None:
        """The open item's photo credit (FlickrCI3D's ``license`` entry), shown wherever the photo is."""
        license = self.item.item.extra.get("license") if self.item is not None else None
        return photo_credit(license) if isinstance(license, dict) else None

    def open_pair(self, pair_id: int | None, _left: bool = False) -> None:
        if not _left:
            self.leaving.emit()
        self.shown = self.overlay_faces = None
        self.overlay_due = True
        self._load_bodies(pair_id)
        self.editor.open_pair(pair_id)
        self.pair_opened.emit(pair_id)

    def refresh_pairs(self) -> None:
        """Read the open item's pairs again (their roles or statuses changed)."""
        if self.item is not None:
            self.item.pairs = self.project.pairs(self.item.item.id)

    def walk_items(self) -> list[Item]:
        """The items next/previous walks: the review queue in review mode, else the listed items, else all."""
        return (self.queue() if self.queue is not None else None) or self.listed_items() or self.project.items()

    def step_item(self, step: int) -> None:
        items = self.walk_items()
        if not items or self.item is None:
            return
        ids = [i.id for i in items]
        here = ids.index(self.item.item.id) if self.item.item.id in ids else -1
        self.open_item(ids[(here + step) % len(ids)])

    def step_pair(self, step: int = 1) -> None:
        if self.item is None or not self.item.pairs:
            return
        ids = [p.id for p in self.item.pairs]
        here = ids.index(self.pair_key) if self.pair_key in ids else -1
        self.open_pair(ids[(here + step) % len(ids)])

    def submit_and_next(self) -> None:
        """Mark the item annotated and open the next one."""
        if self.item is None:
            return
        self.leaving.emit()
        self.project.set_item_status(self.item.item.id, "annotated")
        self.step_item(1)

    def choose_person(self, index: int) -> None:
        """Two clicks on persons' boxes make them persons A and B: their pair opens, or is created
        (an undoable step, contact class unset). The clicked person is the selected one."""
        if self.item is None:
            return
        idx = self.item.persons[index].idx
        self.select_person(idx)
        self._box_clicks = (self._box_clicks + [idx])[-2:]
        if len(self._box_clicks) < 2 or self._box_clicks[0] == self._box_clicks[1]:
            self.message.emit(f"Person #{idx} chosen as A; click person B's box", 4000)
            self._box_clicks = [idx]
            return
        person_a, person_b = self._box_clicks
        self._box_clicks = []
        self.persons.add_pair(person_a, person_b)

    def select_person(self, idx: int | None) -> None:
        """Make ``idx`` the person box edits and Delete person act on (None: none)."""
        if idx != self.selected_person:
            self.selected_person = idx
            self.persons_changed.emit()

    def reload_persons(self, pair_id: int | None = -1) -> None:
        """Read the open item's persons and pairs again (its image stays) after an edit, undo or redo;
        open ``pair_id`` (-1: the open pair if it still exists; None or gone: the item's first pair)."""
        if self.item is None:
            return
        item_id = self.item.item.id
        self.item.persons, self.item.pairs = self.project.persons(item_id), self.project.pairs(item_id)
        if self.selected_person is not None and self.item.person(self.selected_person) is None:
            self.selected_person = None
        ids = [p.id for p in self.item.pairs]
        wanted = self.pair_key if pair_id == -1 else pair_id
        wanted = wanted if wanted in ids else (ids[0] if ids else None)
        if wanted != self.pair_key or pair_id != -1:
            self.open_pair(wanted)
        self.persons_changed.emit()
        self.items_changed.emit()

    def _item_step_undone(self, entry) -> None:
        """Undo or redo changed the item's persons or pairs: a pair brought back opens."""
        state = self.project.history(entity=entry.entity, entity_id=entry.entity_id)[-1:]
        back = entry.entity == "pair" and state and state[0].after is not None
        self.reload_persons(entry.entity_id if back else -1)

    # -- who edits, and what others edit ----------------------------------------------
    @property
    def user(self) -> str:
        """The annotator every edit of the session is attributed to."""
        return self.project.actor

    def set_user(self, name: str) -> None:
        """Edit as ``name`` from now on (the open pair is read again: a second annotator edits their own version)."""
        from contactlab.errors import ContactLabError

        name = name.strip()
        if not name:
            raise ContactLabError("an annotator name cannot be empty", field="annotator")
        if name == self.project.actor:
            return
        self.leaving.emit()
        self.project.actor = name
        if self.pair_key is not None:
            self.editor.open_pair(self.pair_key)
        self.history.changed.emit()
        self.items_changed.emit()
        self.user_changed.emit(name)

    def poll_changes(self) -> tuple[set[int], set[int]]:
        """Read the edits others made since the last call and redraw what they touched; (item ids, pair ids)."""
        from contactlab.io.store.watch import ChangeWatcher, touched

        if self.watcher is None:
            self.watcher = ChangeWatcher(self.project)
        entries = self.watcher.news()
        if not entries:
            return set(), set()
        items, pairs = touched(self.project, entries)
        fits = any(e.entity == "fit" for e in entries)
        if self.item is not None and self.item.item.id in items:
            self._refresh_item(pairs, fits)
        elif self.pair_key in pairs:
            self._refresh_pair(fits)
        if items:
            self.items_changed.emit()
        self.changed_elsewhere.emit(items, pairs)
        return items, pairs

    def _refresh_item(self, pairs: set[int], fits: bool) -> None:
        """The open item changed elsewhere: its record, persons and pairs again, and the open pair if touched."""
        from contactlab.errors import ContactLabError

        item_id = self.item.item.id
        try:
            self.item.item = self.project.item(item_id)
        except ContactLabError:  # the item was removed: show the first listed one
            self.item = None
            items = self.listed_items() or self.project.items()
            if items:
                self.open_item(items[0].id)
            return
        self.item.persons, self.item.pairs = self.project.persons(item_id), self.project.pairs(item_id)
        if self.pair_key is not None and self.pair_key not in {p.id for p in self.item.pairs}:
            self.open_item(item_id)  # the open pair was deleted
            return
        if self.pair_key in pairs:
            self._refresh_pair(fits)
        self.item_refreshed.emit(item_id)

    def _refresh_pair(self, fits: bool) -> None:
        self.editor.reload()
        self.history.changed.emit()
        if fits and self.shown is None:  # a fit stored elsewhere: pose the pair's shown fit again (not while
            self.show_stored()           # a fit runs or is proposed here)

    # -- bodies ----------------------------------------------------------------------
    def _load_bodies(self, pair_id: int | None = -1) -> None:
        pair_id = self.pair_key if pair_id == -1 else pair_id
        self.bodies = {}
        if pair_id is None or self.model is None:
            return
        fit = shown_fit(self.project, pair_id, self.frame)
        if fit is not None:
            self.bodies = self.posed(fit)

    def posed(self, fit: Fit, model=None) -> dict[int, np.ndarray]:
        """``fit``'s posed bodies, posed once and kept (the newest :data:`POSED_KEPT` fits); any thread."""
        with self._posed_lock:
            bodies = self._posed.get(fit.id)
        if bodies is None:
            bodies = posed_bodies(model or self.model, fit)
            with self._posed_lock:
                while len(self._posed) >= POSED_KEPT:
                    self._posed.pop(next(iter(self._posed)))
                self._posed[fit.id] = bodies
        return bodies

    def set_frame(self, frame: int | None) -> None:
        """Show the open pair at a video's ``frame``: that frame's shown fit (the scene and the overlay)."""
        if frame == self.frame:
            return
        self.frame = frame
        if self.shown is None:  # a running fit or a proposal stays on screen
            self._load_bodies()
            self.bodies_changed.emit(False)

    def pair_vertices(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(A, B) camera-frame vertices the scene shows for the open pair, or None (no fit, no model)."""
        ann = self.editor.annotation
        if ann is None:
            return None
        if self.shown is not None:
            return self.shown[0], self.shown[1]
        if ann.person_a not in self.bodies or ann.person_b not in self.bodies:
            return None
        return self.bodies[ann.person_a], self.bodies[ann.person_b]

    def show_vertices(self, vertices: np.ndarray, overlay_faces: np.ndarray | None = None,
                      frame: bool = False, overlay: bool = True) -> None:
        """Show the open pair posed by (2, V, 3) ``vertices`` (a fit running or proposed, a reviewed fit);
        ``frame`` asks the scene to frame them (a fit's first step may start far from the stored bodies);
        ``overlay=False``: the image overlay may lag behind (a running fit's step between slow passes)."""
        if self.editor.annotation is None or self.model is None:
            return
        self.shown, self.overlay_faces, self.overlay_due = vertices, overlay_faces, overlay
        self.bodies_changed.emit(frame)

    def show_stored(self) -> None:
        """Show the pair's stored shown fit again (after a cancel, keep, revert or undo)."""
        self.shown = self.overlay_faces = None
        self.overlay_due = True
        self._load_bodies()
        self.bodies_changed.emit(False)


class Suggestions:
    """Contact suggestions for the open pair: propose (G), accept (Y), dismiss (N).

    :meth:`suggest` runs :func:`~contactlab.annotate.suggestions.suggest_contacts`
    on the bodies the scene shows; the first proposal is marked as both sides'
    pending picks; accepting adds it as an (undoable) correspondence.
    ``changed`` fires when the list changes.
    """

    def __init__(self, session: Session, threshold: float | None = None) -> None:
        from contactlab.annotate.suggestions import SUGGEST_DISTANCE_M

        self.session = session
        self.threshold = SUGGEST_DISTANCE_M if threshold is None else threshold
        self.suggestions: list = []
        self._pair = None
        self.changed = Event()
        session.editor.changed.connect(self._pair_changed)

    @property
    def current(self):
        return self.suggestions[0] if self.suggestions else None

    def suggest(self) -> int:
        """Propose the close region pairs of the shown bodies; returns how many."""
        from contactlab.annotate.suggestions import suggest_contacts

        s = self.session
        posed, ann = s.pair_vertices(), s.editor.annotation
        if posed is None or ann is None or s.scheme is None or s.model is None:
            s.message.emit("No fitted bodies to suggest contacts from", 5000)
            return 0
        self._pair = s.pair_key
        self.suggestions = suggest_contacts(posed[0], posed[1], s.model.faces, s.scheme.vertex_region,
                                            s.scheme.face_region, self.threshold, s.editor.correspondences)
        self._show()
        return len(self.suggestions)

    def accept(self) -> None:
        suggestion = self.current
        if suggestion is None:
            return
        self.suggestions.pop(0)
        self.session.editor.cancel()
        self.session.editor.add_correspondence(suggestion.correspondence)
        self._show()

    def dismiss(self) -> None:
        if self.current is not None:
            self.suggestions.pop(0)
            self._show()

    def _show(self) -> None:
        s, suggestion = self.session, self.current
        if suggestion is None:
            s.editor.cancel()
            s.message.emit("No (more) contact suggestions", 5000)
        else:
            corr = suggestion.correspondence
            s.editor.set_pending(PickedPoint(corr.region_a, corr.face_a, corr.vertex_a),
                                 PickedPoint(corr.region_b, corr.face_b, corr.vertex_b))
            names = s.scheme.names
            s.message.emit(f"Suggestion ({len(self.suggestions)} left): A {names[corr.region_a]} \u2194 "
                           f"B {names[corr.region_b]}, {1000 * suggestion.distance:.0f} mm apart - Y accept, N dismiss", 0)
        self.changed.emit()

    def _pair_changed(self) -> None:
        if self.suggestions and self.session.pair_key != self._pair:
            self.suggestions = []
            self.changed.emit()


def photo_credit(license: dict) -> str | None:
    """"Photo: AUTHOR, CC BY 2.0, URL" from a FlickrCI3D ``license`` entry (None when it names nobody)."""
    import re

    author, url = license.get("original_user_nickname"), license.get("original_url")
    match = re.search(r"creativecommons\.org/licenses/([a-z-]+)/([0-9.]+)", str(license.get("original_license_url", "")))
    terms = f"CC {match.group(1).upper()} {match.group(2)}" if match else license.get(
        "original_license_url")
    parts = [str(p) for p in (author, terms, url) if p]
    return "Photo: " + ", ".join(parts) if author or url else None
