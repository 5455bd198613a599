"""`import`: a user's mesh file (GLB, OBJ, PLY, ...) as a kit scene folder that every command takes."""
from __future__ import annotations

from .common import add_mesh_input, add_output


def register(sub) -> None:
    p = sub.add_parser("import", help="a mesh file (GLB, OBJ, PLY, ...) as a kit scene folder",
                       description="Write a kit scene folder (mesh.glb + scene.json, with the floors found and "
                                   "objects placed on them) from a mesh file, and say what was found: levels, "
                                   "navigable area, objects kept as goals and why others were dropped. "
                                   "`floorplan DIR` and `collect --scenes PARENT_OF_DIR` then take it.")
    p.add_argument("mesh", help="the mesh file (GLB, GLTF, OBJ, PLY, ...), metres")
    add_output(p, "the new scene's mesh.glb and scene.json (e.g. my_scenes/house)")
    add_mesh_input(p, "the file")
    p.add_argument("--name", default=None, help="scene name (default: the --out folder's name)")
    p.add_argument("--simplify", type=int, default=None, metavar="FACES",
                   help="also store a copy decimated to about FACES faces for the simulator to draw "
                        "(faster frames); floor plans, maps and collisions keep the full mesh (default: "
                        "no copy)")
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
