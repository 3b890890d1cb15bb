"""Widgets that show one thing and emit what the user pointed at.

Views hide VTK and QGraphicsScene the way pyvista hides VTK: they take
meshes, colours and images, and emit Qt signals; they hold no annotation.
"""

from contactlab.app.views.image_view import ImageView, PersonOverlay
from contactlab.app.views.mesh_view import CAMERA_PRESETS, MeshView
from contactlab.app.views.pick_view import PickView
from contactlab.app.views.scene_view import SceneView
from contactlab.app.views.timeline import TimelineView

__all__ = ["CAMERA_PRESETS", "ImageView", "MeshView", "PersonOverlay", "PickView", "SceneView",
           "TimelineView"]
