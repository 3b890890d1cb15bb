"""The open item's persons, keypoints and pairs as the annotator's undoable edits (no Qt).

Draw a box to add a person, move or resize a box, delete a person, drag a
keypoint, mark one not visible, create a pair (two boxes or the persons
list) with its contact class unset until chosen, delete a pair. Each is one
row of the store's history (action ``app: ...``, like every edit of the
window), so :class:`~contactlab.workbench.history.History` undoes and redoes
it with the pair's other steps, and ``contactlab fit`` / the window's next
fit read the keypoints from the store as edited. The rules of a pair (the
two persons exist, not twice) are :mod:`contactlab.io.pairing`'s.
"""

from __future__ import annotations

from contactlab.annotate.signature import UNSET_CLASS
from contactlab.errors import ContactLabError
from contactlab.workbench.history import APP_PREFIX

MIN_BOX_PX = 4.0  # a smaller box is a slip of the mouse, not a person
VISIBLE_CONFIDENCE = 1.0  # a keypoint the annotator placed is certain
HIDDEN_CONFIDENCE = 0.0  # below the drawing threshold: not visible, not fitted


def normal_box(box) -> list[float]:
    """``[x0, y0, x1, y1]`` with x0 <= x1 and y0 <= y1."""
    x0, y0, x1, y1 = (float(v) for v in box)
    return [min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)]


class PersonEdits:
    """Edits of the open item of ``session`` (see the module docstring); each returns True when stored."""

    def __init__(self, session) -> None:
        self.session = session

    @property
    def project(self):
        return self.session.project

    def _person(self, idx: int):
        person = None if self.session.item is None else self.session.item.person(idx)
        if person is None:
            raise ContactLabError(f"the open item has no person {idx}")
        return person

    def _done(self, pair_id: int | None = -1) -> None:
        """A step was stored: undo/redo texts and the item's persons and pairs are read again."""
        self.session.history.changed.emit()
        self.session.reload_persons(pair_id)

    # -- persons -----------------------------------------------------------------
    def add_person(self, box) -> int | None:
        """A person from a drawn box (no keypoints yet: Item > Detect keypoints fills them); returns its id."""
        if self.session.item is None:
            return None
        box = normal_box(box)
        if box[2] - box[0] < MIN_BOX_PX or box[3] - box[1] < MIN_BOX_PX:
            return None
        item_id = self.session.item.item.id
        with self.project.edits():
            idx = max((p.idx for p in self.project.persons(item_id)), default=-1) + 1
            person = self.project.add_person(item_id, box=box, source="annotator", idx=idx,
                                             action=f"{APP_PREFIX}add person #{idx}")
        self._done()
        return person.idx

    def set_box(self, idx: int, box) -> bool:
        """Move or resize person ``idx``'s box."""
        person, box = self._person(idx), normal_box(box)
        if person.box is not None and [round(v, 2) for v in person.box] == [round(v, 2) for v in box]:
            return False
        verb = "move" if person.box is not None and _same_size(person.box, box) else "resize"
        self.project.update_person(person.id, f"{APP_PREFIX}{verb} box of #{idx}", box=box)
        self._done()
        return True

    def delete_person(self, idx: int) -> bool:
        """Delete person ``idx`` (refused, with the reason in the status line, while a pair names it)."""
        person = self._person(idx)
        try:
            self.project.delete_person(person.id, f"{APP_PREFIX}delete person #{idx}")
        except ContactLabError as exc:
            self.session.message.emit(exc.message, 6000)
            return False
        self._done()
        return True

    def delete_selected_person(self) -> bool:
        """Delete the selected person (the box clicked last, or the row chosen in the list)."""
        idx = self.session.selected_person
        if idx is None:
            self.session.message.emit("Select a person first (click its box)", 4000)
            return False
        return self.delete_person(idx)

    # -- keypoints ---------------------------------------------------------------------
    def hide_chosen_keypoint(self) -> bool:
        """Mark the keypoint clicked or dragged last not visible."""
        chosen = self.session.selected_keypoint
        if chosen is None:
            self.session.message.emit("Click a keypoint first", 4000)
            return False
        return self.hide_keypoint(*chosen)

    def move_keypoint(self, idx: int, joint: int, x: float, y: float) -> bool:
        """Put keypoint ``joint`` of person ``idx`` at pixel (x, y); it is then visible and certain."""
        person = self._person(idx)
        keypoints = _keypoints(person, joint)
        old = keypoints[joint]
        new = [float(x), float(y), max(VISIBLE_CONFIDENCE, float(old[2]) if len(old) > 2 else 0.0)]
        if [round(v, 2) for v in old[:2]] == [round(v, 2) for v in new[:2]] and len(old) > 2 and old[2] == new[2]:
            return False
        keypoints[joint] = new
        self.project.update_person(person.id, f"{APP_PREFIX}move keypoint {joint} of #{idx}", keypoints=keypoints)
        self.session.selected_keypoint = (idx, joint)
        self._done()
        return True

    def hide_keypoint(self, idx: int, joint: int) -> bool:
        """Mark keypoint ``joint`` of person ``idx`` not visible (kept in place, not fitted)."""
        person = self._person(idx)
        keypoints = _keypoints(person, joint)
        if len(keypoints[joint]) > 2 and keypoints[joint][2] <= HIDDEN_CONFIDENCE:
            return False
        keypoints[joint] = [*keypoints[joint][:2], HIDDEN_CONFIDENCE]
        self.project.update_person(person.id, f"{APP_PREFIX}keypoint {joint} of #{idx} not visible",
                                   keypoints=keypoints)
        self._done()
        return True

    # -- pairs -------------------------------------------------------------------------
    def add_pair(self, person_a: int, person_b: int) -> int | None:
        """Pair two persons (class unset until chosen) and open the pair; an existing pair just opens."""
        from contactlab.io.pairing import find_pair
        from contactlab.annotate.signature import PairAnnotation

        s = self.session
        if s.item is None or person_a == person_b:
            return None
        existing = find_pair(self.project, s.item.item, person_a, person_b)
        if existing is not None:
            s.open_pair(existing.id)
            return existing.id
        for idx in (person_a, person_b):
            self._person(idx)
        pair_id = self.project.add_pair(s.item.item.id, PairAnnotation(person_a, person_b, contact_class=UNSET_CLASS),
                                        action=f"{APP_PREFIX}add pair #{person_a}-#{person_b}")
        self._done(pair_id)
        return pair_id

    def delete_pair(self, pair_id: int | None = None) -> bool:
        """Delete a pair (default: the open one); the item's next pair opens."""
        s = self.session
        pair_id = s.pair_key if pair_id is None else pair_id
        if pair_id is None or s.item is None:
            return False
        ann = self.project.annotation(pair_id)
        self.project.delete_pair(pair_id, f"{APP_PREFIX}delete pair #{ann.person_a}-#{ann.person_b}")
        self._done(None if pair_id == s.pair_key else -1)
        return True


def _same_size(a, b) -> bool:
    return abs((a[2] - a[0]) - (b[2] - b[0])) < 0.01 and abs((a[3] - a[1]) - (b[3] - b[1])) < 0.01


def _keypoints(person, joint: int) -> list[list[float]]:
    if person.keypoints is None or not 0 <= joint < len(person.keypoints):
        raise ContactLabError(f"person {person.idx} has no keypoint {joint}")
    return [list(map(float, point)) for point in person.keypoints]
