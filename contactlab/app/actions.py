"""The window's one table of actions: menu, text, default shortcut and tooltip of each.

Menus, the toolbar's buttons, shortcuts (remappable; saved by
:class:`~contactlab.app.settings.AppSettings` under ``shortcuts/<name>``),
tooltips, the Shortcuts dialog and Help > Keys all read :data:`ACTIONS`; the
window only says which slot each name calls (:func:`build_actions`).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from PySide6.QtGui import QAction, QActionGroup, QKeySequence
from PySide6.QtWidgets import QMainWindow

from contactlab.app.views import CAMERA_PRESETS

# The window's dock panels: name (``show_<name>`` actions, dock object names) -> title.
PANELS = {"items": "Items", "persons": "Persons", "correspondences": "Correspondences", "description": "Description",
          "fit": "Fit", "review": "Review"}
MENUS = {"item": "&Item", "edit": "&Edit", "persons": "&Persons", "mode": "&Mode", "fit": "F&it", "review": "Re&view", "video": "Vi&deo",
         "view": "&View", "help": "&Help"}


@dataclasses.dataclass(frozen=True)
class ActionSpec:
    """One action: ``name`` (its key in settings and in the window's ``actions``), its menu, text,
    default shortcut, tooltip, and whether it toggles; ``separator`` puts a line above it."""

    name: str
    menu: str
    text: str
    key: str = ""
    tip: str = ""
    checkable: bool = False
    separator: bool = False
    group: str = ""  # checkable actions of one group exclude each other
    icon_text: str = ""  # the toolbar's short label


ACTIONS: tuple[ActionSpec, ...] = (
    ActionSpec("previous_item", "item", "&Previous item", "PgUp", "Open the previous item of the list"),
    ActionSpec("next_item", "item", "&Next item", "PgDown", "Open the next item of the list"),
    ActionSpec("submit_next", "item", "&Submit and next", "Ctrl+Return", "Mark the item annotated and open the next"),
    ActionSpec("next_pair", "item", "Next &pair", "]", "Edit the item's next pair of persons"),
    ActionSpec("previous_pair", "item", "Previous p&air", "[", "Edit the item's previous pair of persons"),
    ActionSpec("import", "item", "&Import...", "Ctrl+I", "Import items (every format of contactlab import)",
               separator=True),
    ActionSpec("export", "item", "&Export...", "Ctrl+E", "Export the project (every format of contactlab export)"),
    ActionSpec("relink_images", "item", "&Relink images...", "",
               "Point the items whose image is missing at a folder's same-named files (contactlab relink)"),
    ActionSpec("detect_keypoints", "item", "&Detect keypoints", "",
               "Detect the open item's persons and keypoints (contactlab detect); detected ones are kept"),
    ActionSpec("undo", "edit", "&Undo", "Ctrl+Z", "Undo the pair's last step (also after a restart)"),
    ActionSpec("redo", "edit", "&Redo", "Ctrl+Shift+Z", "Redo the pair's last undone step"),
    ActionSpec("delete", "edit", "&Delete correspondence", "Delete", "Delete the selected correspondence"),
    ActionSpec("deselect", "edit", "Cancel pick / deselect", "Escape", "Forget a waiting pick and the selection"),
    ActionSpec("mirror", "edit", "&Mirror left-right", "M", "Mirror every correspondence left-right"),
    ActionSpec("swap", "edit", "S&wap persons A and B", "S", "Swap persons A and B"),
    ActionSpec("class_0", "edit", "Class 0: no contact", "0", "Contact class 0: no contact", separator=True),
    ActionSpec("class_1", "edit", "Class 1: uncertain", "1", "Contact class 1: uncertain"),
    ActionSpec("class_2", "edit", "Class 2: contact", "2", "Contact class 2: contact"),
    ActionSpec("edit_description", "edit", "Type the &description", "D",
               "Put the cursor in the description (Tab leaves it, the text is kept)", separator=True),
    ActionSpec("edit_comment", "edit", "Type the co&mment", "C",
               "Put the cursor in the comment (the review comment in review mode)"),
    ActionSpec("shortcuts", "edit", "Shortcuts...", "", "Change the keys of every action", separator=True),
    ActionSpec("annotator_name", "edit", "Annotator &name...", "",
               "Who your edits are attributed to (saved; contactlab open --user NAME overrides it)"),
    ActionSpec("draw_box", "persons", "&Draw a person's box", "B",
               "The next drag on the image draws a new person's box (undoable)", checkable=True),
    ActionSpec("delete_person", "persons", "Delete the selected &person", "Shift+Del",
               "Delete the person whose box was clicked last (undoable; not while a pair names it)"),
    ActionSpec("keypoint_not_visible", "persons", "&Keypoint not visible", "H",
               "Mark the keypoint clicked or dragged last not visible (the fit ignores it; undoable)"),
    ActionSpec("pair_persons", "persons", "Pair the &selected persons", "P",
               "Make the two persons selected in the list a pair, contact class unset (undoable)", separator=True),
    ActionSpec("delete_pair", "persons", "Delete the p&air", "Ctrl+Shift+Del", "Delete the open pair (undoable)"),
    ActionSpec("hide_other_persons", "persons", "&Hide other persons", "Ctrl+H",
               "Draw only the pair (and the selected person) on the image", checkable=True, separator=True),
    ActionSpec("frame_pair", "persons", "&Frame the pair", "", "Zoom the image onto each pair that opens",
               checkable=True),
    ActionSpec("region_mode", "mode", "Region mode", "R", "A pick takes the whole region", checkable=True,
               group="mode"),
    ActionSpec("facet_mode", "mode", "Facet mode", "F", "A pick takes the face and vertex too", checkable=True,
               group="mode"),
    ActionSpec("refit", "fit", "&Refit", "Ctrl+F", "Fit the open pair again (the same fit as contactlab fit)"),
    ActionSpec("live_fit", "fit", "&Live re-fitting", "L", "Re-fit after every change of the correspondences",
               checkable=True),
    ActionSpec("cancel_fit", "fit", "&Cancel fit", "Ctrl+.", "Stop the running fit; nothing of it is kept"),
    ActionSpec("keep_fit", "fit", "&Keep fit", "K", "Store the finished fit as the pair's fit (undoable)"),
    ActionSpec("revert_fit", "fit", "Re&vert fit", "Backspace", "Drop the finished fit (undoable)"),
    ActionSpec("flip_a", "fit", "Flip A's facing", "", "Hint for the next fit: person A faces the other way",
               checkable=True, separator=True),
    ActionSpec("flip_b", "fit", "Flip B's facing", "", "Hint for the next fit: person B faces the other way",
               checkable=True),
    ActionSpec("front_a", "fit", "A in front", "", "Hint for the next fit: A is nearer the camera than B",
               checkable=True),
    ActionSpec("front_b", "fit", "B in front", "", "Hint for the next fit: B is nearer the camera than A",
               checkable=True),
    ActionSpec("suggest_contacts", "fit", "Su&ggest contacts", "G", "Propose contacts where the bodies touch",
               separator=True),
    ActionSpec("suggestion_accept", "fit", "Accept suggestion", "Y", "Add the proposed contact"),
    ActionSpec("suggestion_dismiss", "fit", "Dismiss suggestion", "N", "Skip the proposed contact"),
    ActionSpec("review_mode", "review", "&Review mode", "Ctrl+Shift+R", "Judge fits by their metrics and decide",
               checkable=True),
    ActionSpec("review_accept", "review", "&Accept", "Ctrl+1", "Accept the pair's fit"),
    ActionSpec("review_send_back", "review", "&Send back", "Ctrl+2", "Send the pair back (needs a comment)"),
    ActionSpec("review_reject", "review", "Re&ject", "Ctrl+3", "Reject the pair's fit"),
    ActionSpec("adjudicate", "review", "A&djudicate...", "Ctrl+4",
               "Compare both annotators' work on a double-annotated pair and settle it", separator=True),
    ActionSpec("frame_back", "video", "Previous &frame", "Left", "Show the video's previous frame"),
    ActionSpec("frame_forward", "video", "&Next frame", "Right", "Show the video's next frame"),
    ActionSpec("jump_back", "video", "10 frames back", "Shift+Left", "Go 10 frames back"),
    ActionSpec("jump_forward", "video", "10 frames forward", "Shift+Right", "Go 10 frames forward"),
    ActionSpec("play_pause", "video", "&Play / pause", "Space", "Play the video (the fitted bodies follow) or pause"),
    ActionSpec("span_start", "video", "Contact &starts here", "I",
               "Set the start of the contact span at the current frame (inside a span: move its start)",
               separator=True),
    ActionSpec("span_end", "video", "Contact &ends here", "O",
               "Set the end of the contact span at the current frame (after a start: add the span)"),
    ActionSpec("span_add", "video", "&Add a one-frame span", "", "A contact span of the current frame only"),
    ActionSpec("span_remove", "video", "&Remove the span", "Alt+Del", "Remove the contact span at the current frame"),
    ActionSpec("copy_forward", "video", "Copy signature &forward", "Ctrl+Right",
               "Copy the current frame's signature to the next frame and go there"),
    ActionSpec("copy_back", "video", "Copy signature &back", "Ctrl+Left",
               "Copy the current frame's signature to the previous frame and go there"),
    ActionSpec("span_fit", "video", "F&it the span", "",
               "Fit every frame of the contact span at the current frame and store the fits (as contactlab span fit)",
               separator=True),
    *(ActionSpec(f"camera_{name}", "view", f"Camera: {name}", f"Alt+{k + 1}", f"Look from the {name} (every 3D view)",
                 icon_text=name) for k, name in enumerate(CAMERA_PRESETS)),
    ActionSpec("reset_views", "view", "Reset views", "Alt+0", "Reset every 3D view", icon_text="reset"),
    ActionSpec("region_map", "view", "Full region &map", "Shift+R",
               "Colour the bodies by all their regions (else a neutral body with the hovered, picked and "
               "annotated regions drawn)", checkable=True, separator=True),
    *(ActionSpec(f"show_{name}", "view", f"{title} panel", "", f"Show or hide the {title.lower()} panel",
                 checkable=True, separator=k == 0) for k, (name, title) in enumerate(PANELS.items())),
    ActionSpec("reset_layout", "view", "Reset &layout", "", "Put every panel back where it starts, all shown"),
    ActionSpec("keys", "help", "&Keys...", "F1", "Every action and its key"),
)
SPECS = {spec.name: spec for spec in ACTIONS}
DEFAULT_SHORTCUTS: dict[str, str] = {spec.name: spec.key for spec in ACTIONS}


def apply_shortcut(action: QAction, spec: ActionSpec, settings) -> None:
    """Set ``action``'s shortcut from the settings and show it in its tooltip."""
    sequence = QKeySequence(settings.shortcut(spec.name, spec.key))
    action.setShortcut(sequence)
    hint = sequence.toString(QKeySequence.SequenceFormat.NativeText)
    tip = spec.tip or spec.text.replace("&", "")
    action.setToolTip(f"{tip} ({hint})" if hint else tip)


def build_actions(window: QMainWindow, slots: dict[str, Callable[[], None]], settings) -> dict[str, QAction]:
    """Every action of :data:`ACTIONS` in its menu, calling ``slots[name]``; returns them by name."""
    menus = {key: window.menuBar().addMenu(title) for key, title in MENUS.items()}
    groups: dict[str, QActionGroup] = {}
    actions: dict[str, QAction] = {}
    for spec in ACTIONS:
        action = QAction(spec.text, window)
        action.setCheckable(spec.checkable)
        if spec.icon_text:
            action.setIconText(spec.icon_text)
        if spec.group:
            groups.setdefault(spec.group, QActionGroup(window)).addAction(action)
        slot = slots[spec.name]
        action.triggered.connect(lambda _checked=False, s=slot: s())
        apply_shortcut(action, spec, settings)
        if spec.separator:
            menus[spec.menu].addSeparator()
        menus[spec.menu].addAction(action)
        window.addAction(action)
        actions[spec.name] = action
    window.menus = menus
    return actions
