"""``contactlab regions ...``: the 75 contact regions as files, pictures and figures."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from contactlab.cli.model_files import add_trust_option, trust_model_files
from contactlab.errors import ContactLabError

MODELS = ("anny", "smplx")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("regions", help="the 75 contact regions: export, build, render, stats")
    sub = parser.add_subparsers(dest="regions_command", metavar="ACTION", required=True)

    export = sub.add_parser("export", help="write the region map, mirrors and levels as JSON")
    export.add_argument("out", help="output .json file")
    export.add_argument("--model", default="anny", choices=MODELS)
    export.set_defaults(func=run_export)

    build = sub.add_parser("build", help="regenerate the committed region table from the body model")
    build.add_argument("--out", help="output table (default: contactlab/resources/regions_anny.npz)")
    build.set_defaults(func=run_build)

    render = sub.add_parser("render", help="render the front and back of the body coloured by region")
    render.add_argument("out", help="output .png file")
    render.add_argument("--model", default="anny", choices=MODELS)
    render.add_argument("--level", default="75", choices=("75", "37", "17", "9"))
    render.add_argument("--size", type=int, default=900, help="height of the picture in pixels")
    render.add_argument("--no-labels", action="store_true", help="do not print region ids on the picture")
    render.set_defaults(func=run_render)

    imp = sub.add_parser("import", help="import the official region map of another topology (SMPL-X)")
    imp.add_argument("source", help="the dataset's contact_regions.json, or a region id -> vertex ids map "
                                    "(.json or .npz; pickles are refused)")
    imp.add_argument("--model", default="smplx", choices=("smplx",))
    imp.add_argument("--model-path", required=True, help="folder of your SMPL-X model files")
    add_trust_option(imp)
    imp.set_defaults(func=run_import)

    stats = sub.add_parser("stats", help="print each region's area, the area ratio and connectivity")
    stats.add_argument("--model", default="anny", choices=MODELS)
    stats.set_defaults(func=run_stats)


def run_export(args: argparse.Namespace) -> int:
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.atomic import write_json_atomic

    scheme = load_region_scheme(args.model)
    write_json_atomic(args.out, scheme.to_export_dict())
    print(f"wrote {args.out}: {scheme.num_regions} regions on {scheme.num_faces} faces ({scheme.model})")
    return 0


def run_import(args: argparse.Namespace) -> int:
    from contactlab.annotate.regions import (
        PICKLE_SUFFIXES, RegionScheme, read_vertex_map, save_table, scheme_arrays, user_table_path,
    )
    from contactlab.body import load_body_model

    source = Path(args.source)
    if source.suffix.lower() in PICKLE_SUFFIXES:
        read_vertex_map(source)  # refuses before any model file is read
    trust_model_files(args)
    model = load_body_model(args.model, model_path=args.model_path)
    vertices = model.neutral_vertices()
    if source.suffix.lower() == ".npz" or _is_vertex_map(source):
        scheme = RegionScheme.from_vertex_map(source, model.faces, topology=args.model, vertices=vertices)
    else:
        scheme = RegionScheme.from_contact_regions_json(source, args.model, faces=model.faces, vertices=vertices)
    if not scheme.has_mirror:
        raise ContactLabError("the model's mesh is not left-right symmetric: no mirror map", file=args.source)
    out = user_table_path(args.model)
    save_table(out, scheme_arrays(scheme))
    print(f"wrote {out}: {scheme.num_regions} regions on {scheme.num_faces} faces ({args.model})")
    for note in scheme.notes:
        print(f"note: {note}")
    return 0


def _is_vertex_map(path: Path) -> bool:
    """A .json that is a region -> vertex ids map, not the dataset's contact_regions.json."""
    from contactlab.annotate.regions import read_vertex_map

    data = read_vertex_map(path)
    return isinstance(data, dict) and not any(str(key).startswith("rid_to_") for key in data)


def run_build(args: argparse.Namespace) -> int:
    from contactlab.annotate.build_regions import main

    return main([] if args.out is None else ["--out", args.out])


def run_stats(args: argparse.Namespace) -> int:
    from contactlab.annotate.build_regions import MeshGeometry, pieces_per_region, region_areas
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model

    scheme = load_region_scheme(args.model)
    model = load_body_model(args.model)
    geometry = MeshGeometry.of(model.faces, model.neutral_vertices())
    areas = region_areas(geometry, scheme.face_region)
    pieces = pieces_per_region(geometry, scheme.face_region)
    print(f"{'id':>3}  {'name':<32} {'mirror':>6} {'faces':>6} {'area cm2':>9} {'pieces':>6}")
    for region in np.argsort(areas):
        print(
            f"{region:>3}  {scheme.names[region]:<32} {scheme.mirror[region]:>6} "
            f"{len(scheme.region_faces(region)):>6} {areas[region] * 1e4:>9.1f} {pieces[region]:>6}"
        )
    print(f"total area {areas.sum():.3f} m2; max/min area ratio {areas.max() / areas.min():.2f}")
    disconnected = [int(r) for r in np.flatnonzero(pieces != 1)]
    print("every region is one connected patch" if not disconnected else f"regions in several pieces: {disconnected}")
    return 0 if not disconnected else 1


def run_render(args: argparse.Namespace) -> int:
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model

    start = time.monotonic()
    scheme = load_region_scheme(args.model)
    model = load_body_model(args.model)
    render_regions(model.neutral_vertices(), model.faces, scheme, Path(args.out), level=args.level,
                   height=args.size, labels=not args.no_labels)
    print(f"wrote {args.out} ({time.monotonic() - start:.1f} s)")
    return 0


def label_anchors(vertices: np.ndarray, faces: np.ndarray, region: np.ndarray, count: int):
    """For each region: a point of its surface near its centre, and its mean normal."""
    corners = vertices[faces]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    areas = np.linalg.norm(cross, axis=1) / 2
    centroids = corners.mean(axis=1)
    points, normals = np.zeros((count, 3)), np.zeros((count, 3))
    for r in range(count):
        ids = np.flatnonzero(region == r)
        centre = np.average(centroids[ids], axis=0, weights=areas[ids])
        points[r] = centroids[ids[np.argmin(np.linalg.norm(centroids[ids] - centre, axis=1))]]
        mean = cross[ids].sum(axis=0)
        normals[r] = mean / max(np.linalg.norm(mean), 1e-12)
    return points, normals


def render_regions(vertices: np.ndarray, faces: np.ndarray, scheme, out: Path, *, level: str = "75",
                   height: int = 900, labels: bool = True) -> None:
    """Front and back views side by side, each face in its region's colour, ids on the regions facing the camera."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    from contactlab.atomic import atomic_path

    vertices = np.asarray(vertices, dtype=np.float64)
    count = scheme.levels[level].num_regions
    coarse = scheme.levels[level].fine_to_coarse[scheme.face_region]
    anchors, normals = label_anchors(vertices, faces, coarse, count)
    mesh = pv.PolyData(np.asarray(vertices, dtype=np.float64),
                       np.hstack([np.full((len(faces), 1), 3), faces]).ravel())
    mesh.cell_data["colour"] = scheme.region_colors(level)[coarse]
    centre = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
    distance = 2.2 * float(np.ptp(vertices[:, 1]))
    plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=(int(height * 1.2), height), border=False)
    for column, (label, direction) in enumerate((("front", 1.0), ("back", -1.0))):
        plotter.subplot(0, column)
        plotter.set_background("white")
        plotter.add_mesh(mesh, scalars="colour", rgb=True, smooth_shading=False, ambient=0.35, diffuse=0.7)
        plotter.camera_position = [tuple(centre + [0.0, 0.0, direction * distance]), tuple(centre), (0, 1, 0)]
        plotter.camera.view_angle = 30
        plotter.add_text(f"{label} ({count} regions)", font_size=10, color="black")
        facing = np.flatnonzero(normals[:, 2] * direction > 0.2)
        if labels and len(facing):
            plotter.add_point_labels(anchors[facing] + [0.0, 0.0, direction * 0.03], [str(r) for r in facing],
                                     font_size=max(8, height // 80), point_size=1, show_points=False,
                                     shape_opacity=0.55, always_visible=True, text_color="black", shape_color="white")
    with atomic_path(out) as tmp:
        plotter.screenshot(str(tmp.with_suffix(".png")))
        os.replace(tmp.with_suffix(".png"), tmp)
    plotter.close()
