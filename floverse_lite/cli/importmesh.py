"""`import`: a user's mesh file (GLB, OBJ, PLY, ...) as a kit scene folder that every command takes."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("import", help="a mesh file (GLB, OBJ, PLY, ...) as a kit scene folder",
                       description="Write a kit scene folder (mesh.glb + scene.json, with the floors found and "
                                   "objects placed on them) from a mesh file, and say what was found: levels, "
                                   "navigable area, objects kept as goals and why others were dropped. "
                                   "`floorplan DIR` and `collect --scenes PARENT_OF_DIR` then take it.")
    p.add_argument("mesh", help="the mesh file (GLB, GLTF, OBJ, PLY, ...), metres")
    p.add_argument("--out", required=True, help="the scene folder to write (e.g. my_scenes/house)")
    p.add_argument("--objects", default=None,
                   help="object list (JSON: [{category, aabb_min, aabb_max} or {category, center, size, yaw}, ...])")
    p.add_argument("--up", default="auto", choices=("auto", "z", "y", "x"),
                   help="up axis of the file: auto (default: found from the geometry), z, y (glTF) or x")
    p.add_argument("--name", default=None, help="scene name (default: the --out folder's name)")
    p.add_argument("--simplify", type=int, default=None, metavar="FACES",
                   help="also store a copy decimated to about FACES faces for the simulator to draw "
                        "(faster frames); floor plans, maps and collisions keep the full mesh")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..geometry.importer import import_building

    report = import_building(args.mesh, args.out, objects=args.objects, up=args.up, name=args.name,
                             simplify=args.simplify)       # a ValueError becomes one `error:` line (cli.main)
    print(f"up axis: {report.scene.meta['up']} ({report.scene.meta['up_reason']})" if "up_reason"
          in report.scene.meta else f"up axis: {args.up}")
    for line in report.lines():
        print(line)
    return 0
