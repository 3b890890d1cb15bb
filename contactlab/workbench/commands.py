"""Every command the keyboard reaches, by the action name the window's actions table uses (no Qt).

:class:`Workbench` holds one open project's models (session, editor, live fit,
review, suggestions); :data:`COMMANDS` maps an action name to what it does
on them. The window's menus and keys call these (its own view-only actions
-- cameras, dialogs, text focus -- aside), so a test can walk the whole
keyboard flow without a window.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from contactlab.workbench.jobs import InlineRunner, Runner
from contactlab.workbench.live import LiveFitting
from contactlab.workbench.review import Review
from contactlab.workbench.session import Session, Suggestions
from contactlab.workbench.team import Adjudication
from contactlab.workbench.timeline import JUMP, Timeline


@dataclasses.dataclass
class Workbench:
    """The models of one open project; :meth:`create` builds them the way the window does."""

    session: Session
    live: LiveFitting
    review: Review
    suggestions: Suggestions
    adjudication: Adjudication | None = None
    timeline: Timeline | None = None

    @classmethod
    def create(cls, project, runner: Runner | None = None, reviewer: str = "unknown", notify=None,
               config=None) -> "Workbench":
        session = Session(project)
        runner = runner or InlineRunner()
        timeline = Timeline(session)  # first to hear of an opened item: it puts the video's frame in it
        live = LiveFitting(session, notify=notify, config=config)
        timeline.attach_live(live)
        return cls(session, live, Review(session, runner, reviewer), Suggestions(session), Adjudication(session, runner),
                   timeline)

    @property
    def editor(self):
        return self.session.editor

    def run(self, name: str, *args):
        """Run the command ``name`` (an action name of the window)."""
        return COMMANDS[name](self, *args)


def _decide(key: str) -> Callable[[Workbench, str], bool]:
    return lambda w, comment="": w.review.decide(key, comment)


COMMANDS: dict[str, Callable] = {
    "previous_item": lambda w: w.session.step_item(-1),
    "next_item": lambda w: w.session.step_item(1),
    "submit_next": lambda w: w.session.submit_and_next(),
    "next_pair": lambda w: w.session.step_pair(1),
    "previous_pair": lambda w: w.session.step_pair(-1),
    "undo": lambda w: w.editor.undo(),
    "redo": lambda w: w.editor.redo(),
    "delete": lambda w: w.editor.delete_correspondence(),
    "deselect": lambda w: w.editor.cancel(),
    "mirror": lambda w: w.editor.mirror(),
    "swap": lambda w: w.editor.swap(),
    **{f"class_{v}": (lambda w, v=v: w.editor.set_contact_class(v)) for v in (0, 1, 2)},
    "region_mode": lambda w: w.editor.set_mode("region"),
    "facet_mode": lambda w: w.editor.set_mode("facet"),
    "refit": lambda w: w.live.refit(),
    "live_fit": lambda w, on=None: w.live.set_live(not w.live.live if on is None else on),
    "cancel_fit": lambda w: w.live.cancel(),
    "keep_fit": lambda w: w.live.keep(),
    "revert_fit": lambda w: w.live.revert(),
    "flip_a": lambda w: w.editor.flip_facing("A"),
    "flip_b": lambda w: w.editor.flip_facing("B"),
    "front_a": lambda w: w.editor.set_front("A"),
    "front_b": lambda w: w.editor.set_front("B"),
    "delete_person": lambda w: w.session.persons.delete_selected_person(),
    "keypoint_not_visible": lambda w: w.session.persons.hide_chosen_keypoint(),
    "delete_pair": lambda w: w.session.persons.delete_pair(),
    "suggest_contacts": lambda w: w.suggestions.suggest(),
    "suggestion_accept": lambda w: w.suggestions.accept(),
    "suggestion_dismiss": lambda w: w.suggestions.dismiss(),
    "review_mode": lambda w, on=None: w.review.set_active(not w.review.active if on is None else on),
    "review_accept": _decide("accept"),
    "review_send_back": _decide("send_back"),
    "review_reject": _decide("reject"),
    "frame_back": lambda w: w.timeline.step(-1),
    "frame_forward": lambda w: w.timeline.step(1),
    "jump_back": lambda w: w.timeline.step(-JUMP),
    "jump_forward": lambda w: w.timeline.step(JUMP),
    "span_start": lambda w: w.timeline.set_start(),
    "span_end": lambda w: w.timeline.set_end(),
    "span_add": lambda w: w.timeline.add_span(),
    "span_remove": lambda w: w.timeline.remove_span(),
    "copy_forward": lambda w: w.timeline.copy_signature(1),
    "copy_back": lambda w: w.timeline.copy_signature(-1),
    "play_pause": lambda w: w.timeline.toggle_play(),
}
# The window's own actions: views, dialogs, focus, and the background jobs of workbench.jobs.
VIEW_ACTIONS = ("import", "export", "relink_images", "detect_keypoints", "shortcuts", "edit_description", "edit_comment",
                "reset_views", "keys", "camera_front", "camera_back", "camera_left", "camera_right", "camera_top",
                "region_map", "reset_layout", *(f"show_{name}" for name in ("items", "persons", "correspondences",
                                                                             "description", "fit", "review")),
                "annotator_name", "adjudicate")
VIEW_ACTIONS += ("draw_box", "pair_persons", "hide_other_persons", "frame_pair")  # the image view's own
VIEW_ACTIONS += ("span_fit",)  # a background job of the window (Timeline.span_fit_job)
