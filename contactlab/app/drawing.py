"""Everything the window draws: face colours, posed bodies, links, persons, overlay.

:class:`Drawing` subscribes to the workbench session (and review mode) and
redraws the image view, the two pick views and the scene view from their
state; nothing else in the app draws. Face colours: a calm neutral body on
which the region under the cursor, the picked (pending) region and the
regions of the correspondences are drawn (View > Full region map colours
every region instead); a pending pick is marked white, and each
correspondence paints its patch (its facet's surroundings, or its whole
region when it is known at region level only) in its own colour, the same on
both bodies, with its number as a marker on the pick and scene views (the
number of its row in the correspondences table).
"""

from __future__ import annotations

import numpy as np

from contactlab.annotate.signature import Correspondence
from contactlab.app.views.image_view import PersonOverlay, rasterize_meshes
from contactlab.app.views.mesh_view import display_mesh
from contactlab.workbench.session import camera_matrix, project_to_image

PATCH_RADIUS_M = 0.04
ROLE_COLORS = {"A": (255, 120, 60), "B": (70, 170, 255)}
OTHER_PERSON_COLOR = (205, 205, 190)  # every person outside the pair: no other person shares A's or B's colour
CAMERA_TO_VIEW = np.diag([1.0, -1.0, -1.0])  # OpenCV camera frame (y down) -> view frame (y up)
NEUTRAL_OFFSET = np.array([0.45, 0.0, 0.0])
PENDING_COLOR = np.array([255, 255, 255], dtype=np.uint8)
# Distinct, saturated colours for correspondences 1, 2, 3, ... (cycled).
PALETTE = np.array([
    [230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180],
    [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212], [0, 128, 128], [170, 110, 40],
], dtype=np.uint8)


NEUTRAL_BODY = np.array([182, 180, 176], dtype=np.uint8)  # the calm base: no region colours
ANNOTATED_TINT = 0.35  # how much of its correspondence's colour an annotated region takes
HOVER_TINT = 0.45  # how much of its own region colour the region under the cursor takes
MARKER_LIFT_M = 0.012  # markers float this far off the surface, along the face normal
LAYERS_KEPT = 8  # region layers kept (both sides, before and after an edit, its undo and redo)


def correspondence_color(index: int) -> tuple[int, int, int]:
    return tuple(int(c) for c in PALETTE[index % len(PALETTE)])


def marker_text_color(color) -> tuple[int, int, int]:
    """Black or white, whichever reads better on ``color``."""
    r, g, b = (int(c) for c in color)
    return (0, 0, 0) if 0.299 * r + 0.587 * g + 0.114 * b > 150 else (255, 255, 255)


def _tint(colors: np.ndarray, color, amount: float) -> np.ndarray:
    return (colors.astype(np.float32) * (1 - amount) + np.asarray(color, dtype=np.float32) * amount).astype(np.uint8)


def base_face_colors(scheme, level: str) -> np.ndarray:
    """(F, 3) uint8: every face in its region's colour at ``level``, muted so marks stand out."""
    coarse = scheme.levels[level].fine_to_coarse[scheme.face_region]
    colors = scheme.region_colors(level)[coarse].astype(np.float32)
    return (colors * 0.45 + 75).astype(np.uint8)


def coarse_face_region(scheme, level: str) -> np.ndarray:
    """(F,) the region of each face at ``level``."""
    return np.asarray(scheme.levels[level].fine_to_coarse)[scheme.face_region]


class BodyPainter:
    """Colours one body of a pair: base (neutral or the region map), hovered and selected regions, pending
    pick, correspondences; and where each correspondence's marker goes."""

    def __init__(self, scheme, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.scheme = scheme
        self.faces = np.asarray(faces)
        corners = np.asarray(vertices)[self.faces]
        self._centers = corners.mean(axis=1)
        self._by_height = np.argsort(self._centers[:, 1], kind="stable")  # faces by centre height (patch search)
        self._heights = self._centers[self._by_height, 1]
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        self._normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        self._base: dict[str, np.ndarray] = {}
        self._patches: dict[tuple[int | None, int], np.ndarray] = {}
        self._regions: dict[tuple[str, int], np.ndarray] = {}
        self._marker_faces: dict[int, int] = {}
        self._layers: dict[tuple, np.ndarray] = {}  # newest first

    def patch(self, face: int | None, region: int) -> np.ndarray:
        """Faces marked for one side of a correspondence (cached: picks repaint often)."""
        key = (face, region)
        if key not in self._patches:
            faces = np.flatnonzero(self.scheme.face_region == region) if face is None else self._faces_near(face)
            self._patches[key] = faces
        return self._patches[key]

    def _faces_near(self, face: int) -> np.ndarray:
        """The faces whose centre is within :data:`PATCH_RADIUS_M` of ``face``'s, ascending: searched in the
        slab of faces at that height only (a tenth of the body; each new mark of a mirror or pick needs one)."""
        centre = self._centers[face]
        low, high = np.searchsorted(self._heights, (centre[1] - PATCH_RADIUS_M, centre[1] + PATCH_RADIUS_M))
        slab = self._by_height[max(low - 1, 0):high + 1]  # one face more each side: the comparison below decides
        near = np.linalg.norm(self._centers[slab] - centre, axis=1) < PATCH_RADIUS_M
        return np.sort(slab[near])

    def region_faces(self, level: str, region: int) -> np.ndarray:
        """The faces of the ``level`` region that holds the fine region ``region``."""
        coarse = int(self.scheme.levels[level].fine_to_coarse[region])
        key = (level, coarse)
        if key not in self._regions:
            self._regions[key] = np.flatnonzero(coarse_face_region(self.scheme, level) == coarse)
        return self._regions[key]

    def base(self, level: str) -> np.ndarray:
        """The full region map at ``level`` (muted)."""
        if level not in self._base:
            self._base[level] = base_face_colors(self.scheme, level)
        return self._base[level]

    def region_map(self, level: str) -> np.ndarray:
        """(F, 3) every face in its region's own colour at ``level`` (unmuted)."""
        return self.scheme.region_colors(level)[coarse_face_region(self.scheme, level)]

    def colors(self, level: str, side: str, correspondences: tuple[Correspondence, ...],
               selected_region: int | None = None, pending: tuple[int | None, int] | None = None,
               selected_correspondence: int | None = None, hovered_region: int | None = None,
               full_map: bool = False, palette: np.ndarray | None = None) -> np.ndarray:
        """(F, 3) uint8 colours; ``side`` is "a" or "b"; ``selected_region`` and ``hovered_region`` are fine
        regions (drawn as the ``level`` region holding them); ``full_map`` colours every region;
        ``palette`` (N, 3): one colour per correspondence instead of :data:`PALETTE` (e.g. by who made it)."""
        colors = self._regions_layer(level, side, correspondences, full_map, palette).copy()
        for region in (hovered_region, selected_region):
            if region is not None and region >= 0:
                faces = self.region_faces(level, region)
                own = self.scheme.region_colors(level)[int(self.scheme.levels[level].fine_to_coarse[region])]
                colors[faces] = (colors[faces].astype(np.uint16) + 255) // 2 if full_map \
                    else _tint(colors[faces], own, HOVER_TINT if region == hovered_region else 0.7)
        for index, corr in enumerate(correspondences):
            face, region = (corr.face_a, corr.region_a) if side == "a" else (corr.face_b, corr.region_b)
            color = PALETTE[index % len(PALETTE)] if palette is None else palette[index]
            if selected_correspondence == index:
                color = np.minimum(color.astype(np.uint16) + 90, 255).astype(np.uint8)
            colors[self.patch(face, region)] = color
        if pending is not None:
            colors[self.patch(*pending)] = PENDING_COLOR
        return colors

    def _regions_layer(self, level: str, side: str, correspondences, full_map: bool, palette) -> np.ndarray:
        """The colours under the marks: the region map, or the neutral body with the annotated regions lightly
        in their correspondence's colour (kept for the last few: most edits and picks leave it as it was)."""
        regions = tuple(c.region_a if side == "a" else c.region_b for c in correspondences)
        key = (level, full_map) if full_map else (level, regions, None if palette is None else palette.tobytes())
        if key in self._layers:
            return self._layers[key]
        if full_map:
            colors = self.base(level)
        else:
            colors = np.empty((len(self.faces), 3), dtype=np.uint8)
            colors[:] = NEUTRAL_BODY
            for index, region in enumerate(regions):
                faces = self.region_faces(level, region)
                colors[faces] = _tint(colors[faces], PALETTE[index % len(PALETTE)] if palette is None else palette[index],
                                      ANNOTATED_TINT)
        self._layers = {key: colors, **dict(list(self._layers.items())[:LAYERS_KEPT - 1])}
        return colors

    def marker_face(self, face: int | None, region: int) -> int:
        """The face a correspondence's marker stands on: its facet, else the region's face nearest its centre
        among those facing the region's way (so that the marker is seen from where the region is)."""
        if face is not None:
            return int(face)
        if region not in self._marker_faces:
            faces = np.flatnonzero(self.scheme.face_region == region)
            facing = self._normals[faces].sum(axis=0)
            facing /= max(float(np.linalg.norm(facing)), 1e-12)
            aligned = faces[self._normals[faces] @ facing > 0.5]
            faces = aligned if len(aligned) else faces
            centre = self._centers[faces].mean(axis=0)
            self._marker_faces[region] = int(faces[np.argmin(np.linalg.norm(self._centers[faces] - centre, axis=1))])
        return self._marker_faces[region]

    def markers(self, side: str, correspondences, vertices: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) marker positions and (N, 3) outward normals of ``side``'s marks, on ``vertices`` (posed)
        or on the neutral body."""
        faces = [self.marker_face(*((c.face_a, c.region_a) if side == "a" else (c.face_b, c.region_b)))
                 for c in correspondences]
        if not faces:
            return np.zeros((0, 3)), np.zeros((0, 3))
        if vertices is None:
            centers, normals = self._centers[faces], self._normals[faces]
        else:
            corners = np.asarray(vertices)[self.faces[faces]]
            centers = corners.mean(axis=1)
            normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        return centers + normals * MARKER_LIFT_M, normals

    def anchor(self, face: int | None, region: int, vertices: np.ndarray) -> np.ndarray:
        """A 3D point for one side of a correspondence on posed ``vertices`` (line ends)."""
        faces = [face] if face is not None else np.flatnonzero(self.scheme.face_region == region)
        return np.asarray(vertices)[self.faces[faces]].reshape(-1, 3).mean(axis=0)


HEAT_MAX_DEPTH_M = 0.03
HEAT_BASE = np.array([150, 150, 150], dtype=np.float32)
HEAT_DEEP = np.array([230, 20, 20], dtype=np.float32)
HEAT_SHALLOW = np.array([255, 220, 40], dtype=np.float32)


def depth_face_colors(faces: np.ndarray, vertex_depth: np.ndarray, max_depth: float = HEAT_MAX_DEPTH_M) -> np.ndarray:
    """(F, 3) uint8 heat map: grey outside, yellow to red as a face's deepest vertex goes to ``max_depth``."""
    depth = np.asarray(vertex_depth)[np.asarray(faces)].max(axis=1)
    t = np.clip(depth / max_depth, 0.0, 1.0)[:, None]
    colors = HEAT_SHALLOW * (1 - t) + HEAT_DEEP * t
    return np.where(depth[:, None] > 0, colors, HEAT_BASE).astype(np.uint8)


def box_from_keypoints(keypoints: np.ndarray | None):
    if keypoints is None or not len(keypoints):
        return None
    return (*keypoints[:, :2].min(axis=0), *keypoints[:, :2].max(axis=0))


class Drawing:
    """Draws the session into the views; see the module docstring.

    ``level`` is the displayed region level; ``overlay_style`` "silhouette",
    "wireframe" or "off"; ``scene_color_override`` the review's heat map.
    """

    def __init__(self, session, image_view, pick_a, pick_b, scene_view, review=None) -> None:
        self.session, self.review = session, review
        self.image_view, self.pick_a, self.pick_b, self.scene_view = image_view, pick_a, pick_b, scene_view
        self.level = "75"
        self.overlay_style = "silhouette"
        self.full_map = False  # View > Full region map: every region coloured (else the calm neutral body)
        self.hovered: dict[str, int | None] = {"a": None, "b": None}  # the fine region under the cursor
        self.painter: BodyPainter | None = None
        self.neutral = self.faces = None
        self.scene_color_override: tuple[np.ndarray, np.ndarray] | None = None
        self.compared: tuple[tuple[Correspondence, ...], np.ndarray] | None = None  # marks drawn instead, own colours
        self._bodies_key: tuple | None = None
        self._links_key: tuple | None = None
        self._persons_key: tuple | None = None
        self._scene_posed: tuple | None = None  # the posed (A, B) arrays the scene shows
        self.shown_persons: list[int] = []  # the item's persons drawn on the image, in the image view's order
        self._masks: list[tuple] = []  # (vertices, faces, (style, size), intrinsics, mask), newest first
        self._canvases: list[tuple] = []  # (masks A and B, overlay drawn from them), the last two
        editor = session.editor
        editor.changed.connect(self.draw_annotation)
        editor.pending_changed.connect(self.draw_marks)
        session.bodies_changed.connect(self.draw_bodies)
        session.item_loaded.connect(self._item_loaded)
        session.leaving.connect(self._forget_bodies)
        session.pair_opened.connect(lambda _pair: self.scene_view.reset_camera())
        session.pair_opened.connect(lambda _pair: self.frame_pair() if self.frame_on_switch else None)
        session.persons_changed.connect(self.draw_persons)
        self.hide_others = False  # only the pair (and the selected person) drawn on the image
        self.frame_on_switch = True  # the image view zooms onto each pair that opens
        session.model_loaded.connect(lambda _model: self._model_loaded())
        for side, view in (("a", pick_a), ("b", pick_b)):
            view.hovered.connect(lambda region, sd=side: self.set_hovered(sd, region))
        if review is not None:
            review.shown.connect(lambda _which: self.draw_review())
            review.active_changed.connect(lambda on: None if on else self.end_review())

    @property
    def views(self):
        return (self.pick_a, self.pick_b, self.scene_view)

    # -- set up ------------------------------------------------------------------
    def set_mesh(self, neutral: np.ndarray, faces: np.ndarray, scheme) -> None:
        """The pick views and painters on the neutral mesh (before the model may have loaded)."""
        self.neutral, self.faces = neutral, faces
        self.painter = BodyPainter(scheme, neutral, faces)
        display = display_mesh(neutral, faces)  # drawn instead of the full mesh: a third of the triangles
        for view in (self.pick_a, self.pick_b):
            view.set_body(neutral, faces, scheme.face_region, self.painter.colors(self.level, "a", ()), display)
        self.scene_view.set_bodies([(neutral - NEUTRAL_OFFSET, faces, self.painter.colors(self.level, "a", ())),
                                    (neutral + NEUTRAL_OFFSET, faces, self.painter.colors(self.level, "b", ()))],
                                   display)

    def set_level(self, level: str) -> None:
        self.level = level
        self.draw_annotation()

    def set_region_map(self, on: bool) -> None:
        """Colour every region (on) or the calm neutral body with only the regions that matter (off)."""
        self.full_map = bool(on)
        self.draw_marks()

    def set_hovered(self, side: str, region: int) -> None:
        """The region under the cursor on ``side``'s pick view (-1: none): drawn on that view only."""
        region = None if region < 0 else int(region)
        if self.hovered[side] != region:
            self.hovered[side] = region
            self.draw_marks()

    def set_overlay_style(self, style: str) -> None:
        self.overlay_style = style
        self.draw_overlay()

    def _item_loaded(self, _item_id: int) -> None:
        """A new image: shown before its pair opens (which draws its persons and overlay)."""
        missing = self.session.missing_image_text()
        if missing is None:
            self.image_view.set_image(self.session.item.image)
        else:
            item = self.session.item.item
            self.image_view.show_message(missing, (item.width, item.height))
        self._persons_key = None

    def _forget_bodies(self) -> None:
        """Another pair (or the same again) opens: its bodies are drawn anew."""
        self._bodies_key = None

    def _model_loaded(self) -> None:
        """The open pair's stored fit can be posed now."""
        self._bodies_key = self._links_key = None
        self.draw_annotation()
        if self.session.bodies:
            self.scene_view.reset_camera()

    # -- drawing -------------------------------------------------------------------
    def roles(self) -> dict[int, str]:
        ann = self.session.editor.annotation
        return {ann.person_a: "A", ann.person_b: "B"} if ann else {}

    def draw_annotation(self) -> None:
        """Redraw what shows the pair's annotation: persons, posed bodies (when the pair or its roles
        changed), overlay, marks."""
        ann = self.session.editor.annotation
        key = (self.session.pair_key, ann.person_a, ann.person_b) if ann else None
        if self.session.item is not None and (id(self.session.item), key) != self._persons_key:
            self._persons_key = (id(self.session.item), key)  # boxes change colour only with the pair or its roles
            self.draw_persons()
        if key != self._bodies_key:
            self._bodies_key = key
            self._draw_scene_bodies()
            self.draw_overlay()
        self.draw_marks()

    def person_overlays(self) -> list[tuple[int, PersonOverlay]]:
        """(index in the item's persons, what the image shows of it): the pair in focus in A's and B's
        colours, the others faint in one other colour (or left out when hidden), the selected one with handles."""
        if self.session.item is None:
            return []
        roles, selected, overlays = self.roles(), self.session.selected_person, []
        for k, person in enumerate(self.session.item.persons):
            role = roles.get(person.idx, "")
            if self.hide_others and not role and person.idx != selected:
                continue
            keypoints = None if person.keypoints is None else np.asarray(person.keypoints, dtype=float)
            box = person.box or box_from_keypoints(keypoints)
            if box is not None:
                overlays.append((k, PersonOverlay(tuple(box), keypoints, person.layout or "coco17",
                                                  ROLE_COLORS[role] if role else OTHER_PERSON_COLOR, role, person.idx,
                                                  dimmed=bool(roles) and not role and person.idx != selected,
                                                  selected=person.idx == selected)))
        return overlays

    def draw_persons(self) -> None:
        overlays = self.person_overlays()
        self.shown_persons = [k for k, _overlay in overlays]  # image view index -> index in the item's persons
        self.image_view.set_persons([overlay for _k, overlay in overlays])

    def set_hide_others(self, on: bool) -> None:
        self.hide_others = bool(on)
        if self.session.item is not None:
            self.draw_persons()

    def frame_pair(self) -> None:
        """Zoom the image view onto the open pair's two persons (the whole image without a pair)."""
        item, ann = self.session.item, self.session.editor.annotation
        if item is None or ann is None:
            self.image_view.fit_image()
            return
        boxes = []
        for idx in (ann.person_a, ann.person_b):
            person = item.person(idx)
            if person is not None:
                boxes.append(person.box or box_from_keypoints(
                    None if person.keypoints is None else np.asarray(person.keypoints, dtype=float)))
        self.image_view.frame_boxes(boxes)

    def draw_bodies(self, frame: bool = False) -> None:
        """The session's shown bodies changed (a fit step, a candidate, a review, the stored fit)."""
        self._scene_posed = None  # drawn anew, even from the same arrays
        self._draw_scene_bodies()
        self._links_key = None
        self.draw_links(self.session.editor.correspondences)
        if frame:
            self.scene_view.reset_camera()  # renders: bodies and links in one frame
        if self.session.overlay_due:  # a running fit's step: its live fitting says when (its slow passes)
            self.draw_overlay(self.session.overlay_faces)

    def _draw_scene_bodies(self) -> None:
        if self.painter is None:
            return
        posed = self.session.pair_vertices()
        shown = self._scene_posed
        if posed is not None and shown is not None and posed[0] is shown[1] and posed[1] is shown[0]:
            self._scene_posed = posed  # A and B swapped (an edit, its undo or redo): the scene relabels its bodies
            self.scene_view.swap_bodies()
            return
        self._scene_posed = posed
        if posed is None:
            posed = (self.neutral - NEUTRAL_OFFSET, self.neutral + NEUTRAL_OFFSET)
        else:
            posed = tuple(v @ CAMERA_TO_VIEW.T for v in posed)
        for index, vertices in enumerate(posed):
            self.scene_view.set_vertices(index, vertices)

    def draw_marks(self) -> None:
        """Recolour the three 3D views (hovered and selected regions, pending pick, correspondences) and
        place the numbered markers; a view whose colours and markers are unchanged is not redrawn."""
        if self.painter is None:
            return
        editor = self.session.editor
        corrs = editor.correspondences
        palette = None
        if self.compared is not None:  # the adjudication view: both annotators' marks, coloured by who
            corrs, palette = self.compared
        colors = {}
        for side, view in (("a", self.pick_a), ("b", self.pick_b)):
            pending = editor.pending[side]
            args = (self.level, side, corrs, None if pending is None else pending.region,
                    None if pending is None else (pending.face, pending.region),
                    editor.selected if palette is None else None)
            colors[side] = self.painter.colors(*args, full_map=self.full_map, palette=palette)
            hovered = self.hovered[side]
            view.set_face_colors(colors[side] if hovered is None else self.painter.colors(
                *args, hovered_region=hovered, full_map=self.full_map, palette=palette))
            points, normals = self.painter.markers(side, corrs)
            view.set_markers(points, normals, *self._marker_style(len(corrs)), self._selected_label())
        scene = self.scene_color_override or (colors["a"], colors["b"])
        self.scene_view.set_face_colors(0, scene[0])
        self.scene_view.set_face_colors(1, scene[1])
        self.draw_links(corrs)

    def _selected_label(self) -> str | None:
        selected = self.session.editor.selected
        return None if selected is None else str(selected + 1)

    @staticmethod
    def _marker_style(count: int) -> tuple[list[str], list, list]:
        """Labels ``1..count`` and their colours (the correspondence colours, as in the table)."""
        colors = [correspondence_color(i) for i in range(count)]
        return [str(i + 1) for i in range(count)], colors, [marker_text_color(c) for c in colors]

    def draw_links(self, corrs) -> None:
        """The lines between the two ends of each correspondence on the scene's bodies, numbered at both ends."""
        verts = [self.scene_view.body_vertices(0), self.scene_view.body_vertices(1)]
        key = (corrs, self._bodies_key, self.session.editor.selected)
        if key == self._links_key:
            return
        self._links_key = key
        if verts[0] is None or not corrs:
            self.scene_view.set_links(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
            self.scene_view.set_markers(np.zeros((0, 3)), [], [], [])
            return
        starts = np.array([self.painter.anchor(c.face_a, c.region_a, verts[0]) for c in corrs])
        ends = np.array([self.painter.anchor(c.face_b, c.region_b, verts[1]) for c in corrs])
        colors = np.array([correspondence_color(i) for i in range(len(corrs))], dtype=np.uint8)
        if self.compared is not None and self.compared[0] == corrs:
            colors = self.compared[1]
        self.scene_view.set_links(starts, ends, colors)
        labels, marker_colors, text_colors = self._marker_style(len(corrs))
        self.scene_view.set_markers(np.concatenate([starts, ends]), labels * 2, marker_colors * 2, text_colors * 2,
                                    self._selected_label())

    def draw_overlay(self, faces: np.ndarray | None = None) -> None:
        """Project the pair's shown meshes over the image (silhouette or wireframe), with ``faces``
        instead of the model's when given."""
        s = self.session
        posed = s.pair_vertices()  # None until the model has loaded: camera_matrix imports torch
        intrinsics = None if self.overlay_style == "off" or posed is None or s.item is None or s.item.image is None \
            else camera_matrix(s.item.item, s.item.image.shape)
        if intrinsics is None:
            self.image_view.set_overlay(None)
            return
        faces = s.model.faces if faces is None else faces
        size = s.item.image.shape[:2]
        masks = [self._mask(vertices, faces, intrinsics, size) for vertices in posed]
        canvas = next((c for shown, c in self._canvases if all(map(lambda a, b: a is b, shown, masks))), None)
        if canvas is None:  # (a swap, its undo and redo go back and forth between two canvases)
            canvas = np.zeros((*size, 4), dtype=np.uint8)
            for mask, role in zip(masks, "AB"):  # B over A, as one rasterization would draw them
                canvas[mask] = (*ROLE_COLORS[role], 255)
            self._canvases = [(masks, canvas)] + self._canvases[:1]
        self.image_view.set_overlay(canvas)

    def _mask(self, vertices: np.ndarray, faces: np.ndarray, intrinsics: np.ndarray, size) -> np.ndarray:
        """The pixels one posed body covers (kept for the last few bodies: a swap only recolours them)."""
        for entry in self._masks:
            if entry[0] is vertices and entry[1] is faces and entry[2] == (self.overlay_style, size) \
                    and np.array_equal(entry[3], intrinsics):
                return entry[4]
        rgba = rasterize_meshes(size, [(project_to_image(intrinsics, vertices), faces, (255, 255, 255))],
                                self.overlay_style)
        mask = rgba[..., 3] > 0
        self._masks = [(vertices, faces, (self.overlay_style, size), intrinsics, mask)] + self._masks[:3]
        return mask

    # -- review ----------------------------------------------------------------------
    def draw_review(self) -> None:
        """The reviewed fit is shown: frame it, heat map on the scene, reprojection errors on the image."""
        self.scene_view.reset_camera()  # frame the shown pair (before and after may stand apart)
        depths, faces = self.review.shown_depths(), self.session.model.faces
        self.scene_color_override = None if depths is None else (depth_face_colors(faces, depths[0]),
                                                                 depth_face_colors(faces, depths[1]))
        self.draw_marks()
        self.image_view.set_error_lines(self.review.shown_errors())

    def end_review(self) -> None:
        self.scene_color_override = None
        self.image_view.set_error_lines(np.zeros((0, 4)))
        self.draw_marks()

    # -- two annotators compared -----------------------------------------------------
    def show_compared(self, correspondences, colors) -> None:
        """Draw ``correspondences`` (e.g. both annotators' of a double-annotated pair) in ``colors`` (N, 3),
        instead of the open annotation's, until :meth:`end_compared`."""
        self.compared = (tuple(correspondences), np.asarray(colors, dtype=np.uint8).reshape(-1, 3))
        self.draw_marks()

    def end_compared(self) -> None:
        if self.compared is not None:
            self.compared = None
            self.draw_marks()

    # -- picking helpers -----------------------------------------------------------------
    def correspondence_at(self, side: str, face: int) -> int | None:
        """The newest correspondence whose mark on ``side`` covers ``face`` (Ctrl+click), or None."""
        corrs = self.session.editor.correspondences
        if self.painter is None:
            return None
        for index in reversed(range(len(corrs))):
            corr = corrs[index]
            own_face, region = (corr.face_a, corr.region_a) if side == "a" else (corr.face_b, corr.region_b)
            if face in self.painter.patch(own_face, region):
                return index
        return None
