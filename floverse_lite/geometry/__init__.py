"""Layer 1, geometry: scenes and the maps made from them (paper §3.1-§3.3, supp. A-D).

Nothing here knows of the simulator or of torch. In reading order:

- `grid`: `GridFrame`, the pixel <-> world correspondence of every top-down raster;
- `frames`: the agent frame (x forward, y left) and back;
- `camera`: `Camera`, the pinhole depth camera on the agent (rays, far plane, body band);
- `sceneio`: the `Scene` type and scene folders; `meshfile`: loading a mesh you bring;
  `simplify`: a lighter copy of a large mesh for the simulator to draw;
  `importer`: a user's mesh turned into a kit scene folder (the `import` command);
- `catalogue`: furniture categories, sizes and colours; which rooms hold what;
- `rooms`, `walls`, `furniture`, `scenes`: procedural apartments (footprint and
  rooms, doors and walls, furniture placement, the whole apartment);
  `appearance` and `textures`: the "varied" look (colours, light, procedural textures);
- `floorplan`: floor plans from meshes (Algorithm A1; `meshslice`: the mesh cut into
  contours); `plan_accuracy`: a plan against a generated scene's ground truth;
- `navmap`: navigable maps (supp. B); `objectgoals`: object goals and their
  viewpoints (§3.2, supp. C); `astar`: A* on occupancy grids (§3.3);
- `level`: one level's floor plan, navigable map and object goals, built one way for every caller;
- `typedrooms`: room types written on a plan, and where a category is usually found (the kit's plan variant);
- `pathlength`: geodesic distance fields and the l of SPL on the planning grid (§6).
"""
