"""Offscreen rendering of a synthetic scene through its pinhole camera.

pyvista renders without an X server (EGL); the VTK camera is set up to
match the OpenCV pinhole exactly (camera at the origin looking down +z,
image y down, vertical field of view from fy), so projected keypoints and
boxes line up with the pixels.
"""

from __future__ import annotations

import functools
import math
import os
import re

import numpy as np

# Skin tones, shirt, trousers and shoe colours (RGB 0..1) that people are drawn in.
SKIN_TONES = np.array([[0.96, 0.80, 0.69], [0.87, 0.67, 0.53], [0.76, 0.57, 0.42],
                       [0.55, 0.38, 0.26], [0.40, 0.27, 0.18]])
SHIRT_COLOURS = np.array([[0.20, 0.33, 0.62], [0.62, 0.18, 0.20], [0.22, 0.50, 0.32],
                          [0.85, 0.62, 0.18], [0.45, 0.30, 0.55], [0.90, 0.90, 0.88]])
TROUSER_COLOURS = np.array([[0.15, 0.17, 0.25], [0.35, 0.30, 0.25], [0.25, 0.35, 0.50], [0.20, 0.20, 0.20]])
SHOE_COLOUR = np.array([0.12, 0.10, 0.09])
SKIN, SHIRT, TROUSERS, SHOES = range(4)
_GARMENT_BONES = (
    (SHIRT, re.compile(r"(spine0[1-3]|clavicle|shoulder01|upperarm0[12])")),
    (TROUSERS, re.compile(r"(spine0[45]|pelvis|root|upperleg|lowerleg)")),
    (SHOES, re.compile(r"(foot|toe)")),
)


@functools.lru_cache(maxsize=4)
def clothing_labels(model) -> np.ndarray:
    """(V,) garment of each vertex (SKIN, SHIRT, TROUSERS, SHOES) from its main bone."""
    bone_index, bone_weight = model.skinning_weights
    dominant = bone_index[np.arange(len(bone_index)), bone_weight.argmax(axis=1)]
    labels = np.full(len(dominant), SKIN)
    for bone, name in enumerate(model.bone_labels):
        for garment, pattern in _GARMENT_BONES:
            if pattern.match(name):
                labels[dominant == bone] = garment
                break
    return labels


def person_colours(rng: np.random.Generator, labels: np.ndarray) -> np.ndarray:
    """(V, 3) uint8 colours of one person: a random skin tone, shirt and trousers."""
    palette = np.stack([SKIN_TONES[rng.integers(len(SKIN_TONES))], SHIRT_COLOURS[rng.integers(len(SHIRT_COLOURS))],
                        TROUSER_COLOURS[rng.integers(len(TROUSER_COLOURS))], SHOE_COLOUR])
    return (np.clip(palette[labels], 0, 1) * 255).astype(np.uint8)


def render_scene(
    vertices: np.ndarray,
    faces: np.ndarray,
    colours: np.ndarray,
    camera_matrix: np.ndarray,
    size: tuple[int, int],
    floor: tuple[np.ndarray, np.ndarray] | None = None,
    background: tuple[tuple[float, float, float], tuple[float, float, float]] = ((0.55, 0.6, 0.68), (0.9, 0.92, 0.95)),
) -> np.ndarray:
    """(H, W, 3) uint8 image of the (P, V, 3) camera-frame meshes.

    ``colours`` is (P, V, 3) uint8; ``floor`` is (point, normal) of a floor plane
    in the camera frame; ``background`` the (bottom, top) gradient colours.
    """
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    width, height = size
    plotter = pv.Plotter(off_screen=True, window_size=(width, height), lighting="light_kit")
    try:
        plotter.set_background(background[0], top=background[1])
        cells = np.hstack([np.full((len(faces), 1), 3), faces]).astype(np.int64).ravel()
        for person_vertices, person_colours in zip(vertices, colours):
            mesh = pv.PolyData(np.asarray(person_vertices, dtype=np.float64), cells)
            mesh.point_data["rgb"] = person_colours
            plotter.add_mesh(mesh, scalars="rgb", rgb=True, smooth_shading=True, specular=0.15)
        if floor is not None:
            point, normal = floor
            plane = pv.Plane(center=point, direction=normal, i_size=12, j_size=12)
            plotter.add_mesh(plane, color=(0.62, 0.58, 0.52), ambient=0.3)
        _set_pinhole(plotter, camera_matrix, width, height)
        image = plotter.screenshot(return_img=True)
    finally:
        plotter.close()
    return np.ascontiguousarray(image[..., :3], dtype=np.uint8)


def _set_pinhole(plotter, camera_matrix: np.ndarray, width: int, height: int) -> None:
    """Make the VTK camera the OpenCV pinhole ``camera_matrix`` at the origin."""
    fx, fy, cx, cy = camera_matrix[0, 0], camera_matrix[1, 1], camera_matrix[0, 2], camera_matrix[1, 2]
    camera = plotter.camera
    camera.position = (0.0, 0.0, 0.0)
    camera.focal_point = (0.0, 0.0, 1.0)
    camera.up = (0.0, -1.0, 0.0)
    camera.view_angle = math.degrees(2.0 * math.atan(height / (2.0 * fy)))
    # Principal point offset from the centre, in VTK's normalised window units (y up).
    camera.SetWindowCenter(-2.0 * (cx - width / 2.0) / width, 2.0 * (cy - height / 2.0) / height)
    camera.clipping_range = (0.05, 100.0)
