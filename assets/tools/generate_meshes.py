#!/usr/bin/env python3
"""Generate SpaceVLA's kitchen-object meshes (Wavefront OBJ) and assets/objects.json.

Standard library only, deterministic output.  Every object is built from closed
parts: surfaces of revolution (bodies) and swept circular tubes (handles), plus
boxes for the table.  Parts may interpenetrate, but each part on its own is a
closed, outward-oriented triangle surface; that is verified here every run,
before merging and again on the OBJ text that was written.

Units are metres.  Object frame: z up, origin at the centre of the body's
bottom footprint (the object rests on z = 0), primary handle along +x.  The
table is the exception: its origin is the centre of its TOP surface.

Usage:  python3 assets/tools/generate_meshes.py [--out ASSET_ROOT]
"""

import argparse
import json
import math
import os
import re
import sys

SEGMENTS = 48      # facets around every surface of revolution (fixed by the asset spec)
TUBE_SIDES = 16    # facets around every handle tube; 16 keeps the +/-x, +/-z extremes as vertices
DECIMALS = 6       # coordinates written with 6 decimals (micrometre resolution)


class MeshCheckError(RuntimeError):
    """A generated surface is not closed, not outward-oriented, or degenerate."""


class Part:
    """One closed surface: vertex positions and 0-based, outward CCW triangles."""

    def __init__(self, name, vertices, triangles):
        self.name = name
        self.vertices = vertices
        self.triangles = triangles


# ----------------------------------------------------------------------------------------------
# Small vector helpers (tuples of three floats).

def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def normalize(a):
    length = math.sqrt(dot(a, a))
    if length == 0.0:
        raise ValueError("cannot normalise a zero vector")
    return scale(a, 1.0 / length)


def clean(x):
    """Round to the written precision and drop the sign of zero, so JSON matches the OBJ."""
    x = round(x, DECIMALS)
    return 0.0 if x == 0.0 else x


def clean_vec(v):
    return [clean(c) for c in v]


# ----------------------------------------------------------------------------------------------
# 2D profile pieces, as (r, z) points.

def arc(cr, cz, radius, deg_from, deg_to, steps):
    """Points on a circular arc in the (r, z) half-plane, both ends included."""
    points = []
    for i in range(steps + 1):
        a = math.radians(deg_from + (deg_to - deg_from) * i / steps)
        points.append((cr + radius * math.cos(a), cz + radius * math.sin(a)))
    return points


def vessel_profile(outer_r, height, wall, bottom, base_fillet, rim_steps=6):
    """Open-topped vessel: outer wall up, rounded rim, inner wall down, inner floor, to the axis.

    The profile starts and ends on the axis, so the revolved surface is closed: a
    thick-walled cup whose outside and inside are one surface joined over the rim.
    The rim is a half-circle across the wall so its top is exactly at `height`.
    """
    inner_r = outer_r - wall
    half = wall / 2.0
    profile = [(0.0, 0.0)]
    # Rounded bottom edge: from the flat base (angle -90) up to the outer wall (angle 0).
    profile += arc(outer_r - base_fillet, base_fillet, base_fillet, -90.0, 0.0, 4)
    # Rim: half-circle from the outer wall (0 deg) over the top (90 deg) to the inner wall (180 deg).
    profile += arc(outer_r - half, height - half, half, 0.0, 180.0, rim_steps)
    profile += [(inner_r, bottom), (0.0, bottom)]
    return profile


# ----------------------------------------------------------------------------------------------
# Closed part builders.

def revolve_profile(name, profile, segments=SEGMENTS):
    """Revolve an (r, z) profile about the z axis into a closed surface.

    The profile must start and end on the axis (r == 0) with r > 0 in between;
    those ends become single pole vertices (no zero-area slivers).  Walking the
    profile so that the solid lies on its right-hand side (counter-clockwise
    around the solid's cross-section: base outward, then up the outside) gives
    outward normals with the triangle order used below.
    """
    if profile[0][0] != 0.0 or profile[-1][0] != 0.0:
        raise ValueError(name + ": profile must start and end on the axis")
    if any(r <= 0.0 for r, _ in profile[1:-1]):
        raise ValueError(name + ": interior profile points must have r > 0")

    vertices = []
    rings = []  # per profile point: list of `segments` vertex indices (poles repeat one index)
    for r, z in profile:
        if r == 0.0:
            vertices.append((0.0, 0.0, z))
            rings.append([len(vertices) - 1] * segments)
            continue
        ring = []
        for j in range(segments):
            t = 2.0 * math.pi * j / segments
            vertices.append((r * math.cos(t), r * math.sin(t), z))
            ring.append(len(vertices) - 1)
        rings.append(ring)

    triangles = []
    for i in range(len(profile) - 1):
        lower, upper = rings[i], rings[i + 1]
        for j in range(segments):
            k = (j + 1) % segments
            a, b, c, d = lower[j], lower[k], upper[k], upper[j]
            # Quad split (a, b, c) + (a, c, d); next to a pole one half collapses and is skipped.
            if a != b:
                triangles.append((a, b, c))
            if c != d:
                triangles.append((a, c, d))
    return Part(name, vertices, triangles)


def sweep_tube(name, path, radius, sides=TUBE_SIDES, normal_hint=(0.0, 1.0, 0.0)):
    """Sweep a circle of `radius` along a polyline `path` and cap both ends flat.

    Frames are parallel-transported along the path (no twisting).  For paths in
    the x-z plane with the default hint the frame normal stays +y, so ring
    vertex sides/4 and 3*sides/4 lie exactly in the x-z plane: the handle's
    outermost points are real vertices, which keeps the grasp points on the mesh.
    The path's curvature radius must exceed `radius`, or the tube folds on itself.
    """
    n = len(path)
    tangents = []
    for i in range(n):
        ahead, behind = path[min(i + 1, n - 1)], path[max(i - 1, 0)]
        tangents.append(normalize(sub(ahead, behind)))

    normal = normalize(sub(normal_hint, scale(tangents[0], dot(normal_hint, tangents[0]))))
    vertices = []
    for center, tangent in zip(path, tangents):
        normal = normalize(sub(normal, scale(tangent, dot(normal, tangent))))
        binormal = cross(tangent, normal)
        for k in range(sides):
            phi = 2.0 * math.pi * k / sides
            offset = add(scale(normal, radius * math.cos(phi)), scale(binormal, radius * math.sin(phi)))
            vertices.append(add(center, offset))

    triangles = []
    for i in range(n - 1):
        for k in range(sides):
            kk = (k + 1) % sides
            a, b = i * sides + k, i * sides + kk
            c, d = (i + 1) * sides + kk, (i + 1) * sides + k
            triangles += [(a, b, c), (a, c, d)]

    # Flat caps as fans around a centre vertex; the start cap faces -tangent, the end cap +tangent.
    start, end = len(vertices), len(vertices) + 1
    vertices += [path[0], path[-1]]
    last = (n - 1) * sides
    for k in range(sides):
        kk = (k + 1) % sides
        triangles.append((start, kk, k))
        triangles.append((end, last + k, last + kk))

    part = Part(name, vertices, triangles)
    part.end_rings = (vertices[:sides], vertices[last:last + sides])
    return part


def box(name, lo, hi):
    """Axis-aligned closed box from corner `lo` to corner `hi` (12 triangles)."""
    vertices = []
    for i in range(8):  # bit 0 -> x, bit 1 -> y, bit 2 -> z
        vertices.append((hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1], hi[2] if i & 4 else lo[2]))
    quads = [(0, 2, 3, 1), (4, 5, 7, 6),   # -z, +z
             (0, 1, 5, 4), (2, 6, 7, 3),   # -y, +y
             (0, 4, 6, 2), (1, 3, 7, 5)]   # -x, +x  (each CCW seen from outside)
    triangles = []
    for a, b, c, d in quads:
        triangles += [(a, b, c), (a, c, d)]
    return Part(name, vertices, triangles)


# ----------------------------------------------------------------------------------------------
# Handle centre lines (in the x-z plane at y = 0).

def loop_handle_path(x_wall, z_low, z_high, x_apex, tube_radius, arc_steps=24, leg_steps=2):
    """A sideways 'U' in the x-z plane: straight leg out, half-circle, straight leg back.

    The legs leave the wall horizontally, so each flat end cap is a vertical disc
    that can hide inside a thin wall.  The half-circle's radius is half the leg
    spacing; it must exceed the tube radius or the swept tube would fold on itself.
    Path runs from the upper end (x_wall, z_high) to the lower end (x_wall, z_low).
    """
    r = (z_high - z_low) / 2.0
    zc = (z_high + z_low) / 2.0
    x_turn = x_apex - r
    if r <= tube_radius:
        raise ValueError("handle bend radius %.4f must exceed the tube radius %.4f" % (r, tube_radius))
    if x_turn < x_wall:
        raise ValueError("handle apex too close to the wall for its height")
    path = []
    for i in range(leg_steps):  # upper leg, wall -> turn (turn point added by the arc)
        path.append((x_wall + (x_turn - x_wall) * i / leg_steps, 0.0, z_high))
    for i in range(arc_steps + 1):  # over the outside, top -> bottom
        a = math.pi / 2.0 - math.pi * i / arc_steps
        path.append((x_turn + r * math.cos(a), 0.0, zc + r * math.sin(a)))
    for i in range(1, leg_steps + 1):  # lower leg, turn -> wall
        path.append((x_turn + (x_wall - x_turn) * i / leg_steps, 0.0, z_low))
    return path


def mirror_x(path):
    """Mirror a path through the y-z plane (for the pot's -x handle)."""
    return [(-x, y, z) for x, y, z in path]


def check_hidden_in_wall(part, r_inner, r_outer, z_top, ends=(0, 1)):
    """The tube's end caps (0 = start, 1 = end) must sit inside the vessel wall, or they would
    show in the cavity.  Checks the cap's rim vertices against the straight wall's radii."""
    for end in ends:
        for x, y, z in part.end_rings[end]:
            r = math.hypot(x, y)
            if not (r_inner < r < r_outer and z < z_top):
                raise MeshCheckError("%s: end cap vertex (%.4f, %.4f, %.4f) is outside the wall"
                                     % (part.name, x, y, z))


# ----------------------------------------------------------------------------------------------
# Checks.

def signed_volume(vertices, triangles):
    """Divergence theorem: positive iff a closed surface's triangles face outward."""
    total = 0.0
    for a, b, c in triangles:
        total += dot(vertices[a], cross(vertices[b], vertices[c]))
    return total / 6.0


def check_closed(name, vertices, triangles, min_area=1e-12):
    """Fail loudly unless the surface is a closed, consistently outward-oriented 2-manifold.

    Every directed edge must occur exactly once and its reverse exactly once, i.e.
    each edge is shared by exactly two triangles with opposite orientation.  Also
    rejects zero-area triangles, coincident vertices (which would hide a crack
    behind correct indices) and a non-positive enclosed volume.  Returns the volume.
    """
    seen = {}
    for v in vertices:
        key = tuple(round(c, 9) for c in v)
        if key in seen:
            raise MeshCheckError("%s: coincident vertices at %s" % (name, key))
        seen[key] = True

    directed = {}
    for tri in triangles:
        a, b, c = tri
        if len({a, b, c}) != 3:
            raise MeshCheckError("%s: triangle %s repeats a vertex" % (name, tri))
        area2 = cross(sub(vertices[b], vertices[a]), sub(vertices[c], vertices[a]))
        if 0.5 * math.sqrt(dot(area2, area2)) <= min_area:
            raise MeshCheckError("%s: degenerate triangle %s" % (name, tri))
        for edge in ((a, b), (b, c), (c, a)):
            if edge in directed:
                raise MeshCheckError("%s: edge %s used twice in the same direction" % (name, edge))
            directed[edge] = True
    for a, b in directed:
        if (b, a) not in directed:
            raise MeshCheckError("%s: edge (%d, %d) has no opposite twin (hole)" % (name, a, b))

    volume = signed_volume(vertices, triangles)
    if volume <= 0.0:
        raise MeshCheckError("%s: signed volume %.3e <= 0 (inward-facing)" % (name, volume))
    return volume


# ----------------------------------------------------------------------------------------------
# OBJ output.

def fmt(x):
    return "%.*f" % (DECIMALS, clean(x))


def obj_text(object_name, parts, frame_note):
    """One OBJ file; parts are marked by `# part <name>` comments, face indices are 1-based and global.

    No `g`/`o` groups on purpose: MuJoCo 2.2's OBJ loader keeps only the first group of a file, which
    silently dropped the mug's handle from the simulator's visual mesh.
    """
    lines = ["# SpaceVLA asset '%s', generated by assets/tools/generate_meshes.py; do not edit." % object_name,
             "# Units: metres. %s" % frame_note]
    offset = 1
    for part in parts:
        lines.append("# part %s" % part.name)
        for v in part.vertices:
            lines.append("v %s %s %s" % (fmt(v[0]), fmt(v[1]), fmt(v[2])))
        for a, b, c in part.triangles:
            lines.append("f %d %d %d" % (a + offset, b + offset, c + offset))
        offset += len(part.vertices)
    return "\n".join(lines) + "\n"


def parse_obj_groups(text):
    """Read back our own OBJ: {group: (vertices, 0-based local triangles)}, to check what was written."""
    positions, groups, current = [], {}, None
    for line in text.splitlines():
        fields = line.split()
        if len(fields) >= 3 and fields[0] == "#" and fields[1] == "part":
            current = fields[2]
            groups[current] = []
        elif not fields or fields[0] == "#":
            continue
        elif fields[0] == "v":
            positions.append(tuple(float(f) for f in fields[1:4]))
        elif fields[0] == "f":
            groups[current].append(tuple(int(f) - 1 for f in fields[1:4]))
    result = {}
    for name, tris in groups.items():
        used = sorted({i for t in tris for i in t})
        local = {g: l for l, g in enumerate(used)}
        result[name] = ([positions[g] for g in used], [tuple(local[i] for i in t) for t in tris])
    return result


def write_obj(path, object_name, parts, frame_note):
    """Write the OBJ, then re-read it and re-run check_closed on the rounded numbers."""
    text = obj_text(object_name, parts, frame_note)
    with open(path, "w", newline="\n") as f:
        f.write(text)
    for group, (vertices, triangles) in parse_obj_groups(text).items():
        check_closed("%s.obj[%s]" % (object_name, group), vertices, triangles)
    return len(text.encode())


# ----------------------------------------------------------------------------------------------
# The objects.  Each builder returns (parts, grasp affordances, frame note).

FRAME_RESTING = ("Object frame: z up, origin at the centre of the body's bottom footprint "
                 "(object rests on z = 0), primary handle along +x.")
FRAME_ROUND = ("Object frame: z up, origin at the centre of the body's bottom footprint "
               "(object rests on z = 0); no handle, so +x is just a fixed reference direction.")
FRAME_TABLE = ("Table frame: z up, origin at the centre of the TOP surface (top at z = 0, "
               "legs reach z = -0.75), length 1.2 m along x, width 0.8 m along y.")


def grasp(name, point, approach, note):
    return {"name": name, "point": clean_vec(point), "approach": clean_vec(normalize(approach)),
            "description": note}


def build_mug():
    R, H, wall, bottom = 0.04, 0.095, 0.004, 0.006
    body = revolve_profile("body", vessel_profile(R, H, wall, bottom, base_fillet=0.003))
    tube_r, apex = 0.006, 0.069          # centre line apex; tube's outer surface reaches x = 0.075
    # Ends at mid-wall (r = 0.038) so the end discs hide inside the 4 mm wall.
    handle = sweep_tube("handle", loop_handle_path(R - wall / 2, 0.025, 0.075, apex, tube_r), tube_r)
    check_hidden_in_wall(handle, R - wall, R, H)
    grasps = [
        grasp("handle", (apex + tube_r, 0.0, 0.05), (1.0, 0.0, 0.0),
              "outermost point of the handle loop (outer tube surface), gripper comes from +x"),
        grasp("rim", (-(R - wall / 2), 0.0, H), (0.0, 0.0, 1.0),
              "top of the rim on the side opposite the handle (-x), mid-wall; gripper comes from above"),
    ]
    return [body, handle], grasps, FRAME_RESTING


def build_pot():
    R, H, wall, bottom = 0.09, 0.11, 0.004, 0.005
    body = revolve_profile("body", vessel_profile(R, H, wall, bottom, base_fillet=0.004))
    tube_r, apex = 0.006, 0.114          # outer tube surface reaches |x| = 0.12, 0.03 beyond the wall
    path = loop_handle_path(R - wall / 2, 0.08, 0.10, apex, tube_r)
    handles = [sweep_tube("handle_pos_x", path, tube_r), sweep_tube("handle_neg_x", mirror_x(path), tube_r)]
    for h in handles:
        check_hidden_in_wall(h, R - wall, R, H)
    grasps = [
        grasp("handle_pos_x", (apex + tube_r, 0.0, 0.09), (1.0, 0.0, 0.0),
              "outermost point of the +x loop handle, gripper comes from +x"),
        grasp("handle_neg_x", (-(apex + tube_r), 0.0, 0.09), (-1.0, 0.0, 0.0),
              "outermost point of the -x loop handle, gripper comes from -x"),
    ]
    return [body] + handles, grasps, FRAME_RESTING


def build_thermos():
    R, H, shoulder, foot = 0.035, 0.20, 0.008, 0.003
    body_profile = [(0.0, 0.0)]
    body_profile += arc(R - foot, foot, foot, -90.0, 0.0, 3)                   # small rounded foot
    body_profile += arc(R - shoulder, H - shoulder, shoulder, 0.0, 90.0, 6)    # rounded shoulder
    body_profile += [(0.0, H)]
    body = revolve_profile("body", body_profile)
    # Cap: visible from z = 0.20 to 0.25; its bottom sinks 5 mm into the body so the shoulder
    # rounding leaves no gap under the cap's edge (the hidden overlap does not matter).
    cap_r, cap_top, cap_edge = 0.03, 0.25, 0.003
    cap_profile = [(0.0, H - 0.005), (cap_r, H - 0.005)]
    cap_profile += arc(cap_r - cap_edge, cap_top - cap_edge, cap_edge, 0.0, 90.0, 3)
    cap_profile += [(0.0, cap_top)]
    cap = revolve_profile("cap", cap_profile)
    grasps = [
        grasp("body", (R, 0.0, 0.10), (1.0, 0.0, 0.0),
              "side of the body at mid-height, gripper comes from +x"),
        grasp("cap", (0.0, 0.0, cap_top), (0.0, 0.0, 1.0),
              "centre of the cap's top face, gripper comes from above"),
    ]
    return [body, cap], grasps, FRAME_ROUND


def build_saucepan():
    R, H, wall, bottom = 0.08, 0.07, 0.004, 0.005
    body = revolve_profile("body", vessel_profile(R, H, wall, bottom, base_fillet=0.004))
    tube_r = 0.009
    start = (R - wall / 2, 0.0, 0.06)    # starts at mid-wall, below the rim
    end = (0.26, 0.0, 0.085)             # rises 25 mm over 18 cm (about 8 degrees)
    steps = 12
    path = [add(start, scale(sub(end, start), i / steps)) for i in range(steps + 1)]
    handle = sweep_tube("handle", path, tube_r)
    check_hidden_in_wall(handle, R - wall, R, H, ends=(0,))  # the far end is the free tip
    # Grip point: 3/4 along the handle, on the tube's upper surface (offset along the normal
    # that is perpendicular to the axis in the x-z plane); the gripper comes along that normal.
    axis = normalize(sub(end, start))
    up = cross(axis, (0.0, 1.0, 0.0))    # = (-sin a, 0, cos a): points up, perpendicular to the axis
    grip = add(add(start, scale(sub(end, start), 0.75)), scale(up, tube_r))
    grasps = [
        grasp("handle", grip, up, "top of the long handle, 3/4 of the way out; gripper comes from above"),
        grasp("rim", (-(R - wall / 2), 0.0, H), (0.0, 0.0, 1.0),
              "top of the rim opposite the handle (-x), mid-wall; gripper comes from above"),
    ]
    return [body, handle], grasps, FRAME_RESTING


def build_table():
    half_x, half_y, top_t = 0.6, 0.4, 0.04
    leg, inset, floor_z = 0.05, 0.05, -0.75
    parts = [box("top", (-half_x, -half_y, -top_t), (half_x, half_y, 0.0))]
    # Legs are visible from z = -0.04 to -0.75; their tops sink 5 mm into the slab so the
    # union has no coplanar contact faces.
    for sx, sy, label in ((1, 1, "pp"), (-1, 1, "np"), (-1, -1, "nn"), (1, -1, "pn")):
        x_out, y_out = sx * (half_x - inset), sy * (half_y - inset)
        x_in, y_in = x_out - sx * leg, y_out - sy * leg
        lo = (min(x_in, x_out), min(y_in, y_out), floor_z)
        hi = (max(x_in, x_out), max(y_in, y_out), -top_t + 0.005)
        parts.append(box("leg_" + label, lo, hi))
    return parts, [], FRAME_TABLE


OBJECTS = [
    ("mug", build_mug),
    ("pot", build_pot),
    ("thermos", build_thermos),
    ("saucepan", build_saucepan),
    ("table", build_table),
]


# ----------------------------------------------------------------------------------------------

def bounding_box(parts):
    lo = [min(v[i] for p in parts for v in p.vertices) for i in range(3)]
    hi = [max(v[i] for p in parts for v in p.vertices) for i in range(3)]
    return {"min": clean_vec(lo), "max": clean_vec(hi)}


def manifest_json(manifest):
    """Indented JSON, but with flat lists (vectors, part names) kept on one line for readability."""
    text = json.dumps(manifest, indent=2)
    flat = re.compile(r"\[\s+([^\[\]{}]*?)\s+\]")
    return flat.sub(lambda m: "[" + ", ".join(x.strip() for x in m.group(1).split(",")) + "]", text) + "\n"


def main(argv=None):
    here = os.path.dirname(os.path.abspath(__file__))
    parser = argparse.ArgumentParser(
        description="Generate SpaceVLA kitchen meshes (OBJ, metres) and objects.json, with "
                    "watertightness/orientation self-checks.")
    parser.add_argument("--out", metavar="DIR", default=os.path.dirname(here),
                        help="asset root to write into: meshes go to DIR/meshes/, the manifest to "
                             "DIR/objects.json (default: the assets/ folder containing this script)")
    args = parser.parse_args(argv)

    mesh_dir = os.path.join(args.out, "meshes")
    os.makedirs(mesh_dir, exist_ok=True)
    manifest = {
        "format_version": 1,
        "units": "metres",
        "generator": "assets/tools/generate_meshes.py",
        "conventions": {
            "object_frame": "z up; origin at the centre of the object's bottom footprint, so it rests "
                            "on z = 0; primary handle (if any) along +x. Exception: table (see its frame).",
            "mesh": "Wavefront OBJ, triangles only, 1-based indices, no normals; one 'g' group per "
                    "closed part; counter-clockwise winding seen from outside.",
            "point": "grasp marker position [x, y, z] in the object frame, on the part's surface.",
            "approach": "unit vector in the object frame pointing from the grasp point towards where "
                        "the gripper comes from (outward surface normal there); the gripper moves "
                        "along -approach to reach the point.",
            "bounding_box": "axis-aligned, in the object frame, computed from the mesh vertices.",
        },
        "objects": {},
    }

    print("%-9s %6s %6s %9s  %s" % ("object", "verts", "tris", "bytes", "parts (volume cm^3)"))
    for name, build in OBJECTS:
        parts, grasps, frame_note = build()
        volumes = [check_closed("%s[%s]" % (name, p.name), p.vertices, p.triangles) for p in parts]
        size = write_obj(os.path.join(mesh_dir, name + ".obj"), name, parts, frame_note)
        if size > 1_000_000:
            raise MeshCheckError("%s.obj is %d bytes (limit ~1 MB)" % (name, size))
        box_ = bounding_box(parts)
        if name != "table" and box_["min"][2] != 0.0:
            raise MeshCheckError("%s does not rest on z = 0 (min z %s)" % (name, box_["min"][2]))
        entry = {"mesh": "meshes/%s.obj" % name, "frame": frame_note,
                 "parts": [p.name for p in parts], "bounding_box": box_}
        if grasps:
            entry["grasp_affordances"] = grasps
        manifest["objects"][name] = entry
        nv = sum(len(p.vertices) for p in parts)
        nt = sum(len(p.triangles) for p in parts)
        detail = ", ".join("%s (%.1f)" % (p.name, v * 1e6) for p, v in zip(parts, volumes))
        print("%-9s %6d %6d %9d  %s" % (name, nv, nt, size, detail))

    with open(os.path.join(args.out, "objects.json"), "w", newline="\n") as f:
        f.write(manifest_json(manifest))
    print("all parts closed and outward-oriented; wrote %s and objects.json" % mesh_dir)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except MeshCheckError as err:
        print("MESH CHECK FAILED: %s" % err, file=sys.stderr)
        sys.exit(1)
