#!/usr/bin/python3
"""SpaceVLA example remote client for spacevla.v1.AnchorService.

Builds a small tabletop scene (table, mug, pot) on a running anchor_server, authors one GRASP anchor
on the mug handle and one PLACE anchor on the table by casting world rays, renders occlusion-aware
DECAL masks for a 224x224 camera looking at the mug, checks the run-length-encoded masks, and lists
the scene's anchors.

Output: stdout holds JSON lines only (one object per line, told apart by "record": "mask" for each
rendered mask, "anchor" for each listed anchor, "frame" for the saved composited frame); progress
messages go to stderr. Exit status: 0 on success, 2 on a gRPC error (its status code and details are
printed), 3 when a reply fails a client-side check, 4 when grpc or the generated stubs cannot be
imported.

Needs Debian's python3-grpcio and python3-protobuf: run it with /usr/bin/python3. Only the standard
library, grpc and the generated stubs (build target spacevla_python_stubs) are used.
"""

import argparse
import json
import math
import os
import sys

DEADLINE_S = 10.0  # every call gets this deadline

# Scene layout (metres, world frame: z up). Object frames have z up and their origin at the bottom
# centre; the table's origin is the centre of its top surface, so objects at z = 0 rest on it.
MUG_POS = (0.10, 0.00, 0.0)
POT_POS = (-0.20, 0.10, 0.0)
MUG_HANDLE_GRASP = (0.075, 0.0, 0.05)  # grasp point on the handle, mug frame
PLACE_XY = (0.0, -0.2)
PLACE_RADIUS_M = 0.03

# Camera: 224x224 pinhole, no distortion, looking at the mug from EYE.
WIDTH = HEIGHT = 224
FX = FY = 200.0
CX = CY = 111.5
EYE = (0.5, -0.4, 0.4)
LOOK_AT = (MUG_POS[0], MUG_POS[1], MUG_POS[2] + 0.05)  # about the middle of the mug
BASE_GREY = 128

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class CheckError(Exception):
    """A reply that does not match what the client expects."""


# ------------------------------------------------------------------------------------------------
# Small vector helpers (no numpy needed).

def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def normalize(a):
    n = math.sqrt(dot(a, a))
    if n < 1e-12:
        raise ValueError("cannot normalise a zero vector")
    return (a[0] / n, a[1] / n, a[2] / n)


def look_at_rotation(eye, target, up=(0.0, 0.0, 1.0)):
    """R_world_cam for an OpenCV optical frame (x right, y down, z forward) at eye looking at target.

    Returns the 3x3 matrix as rows; its columns are the camera axes expressed in the world.
    """
    z = normalize(sub(target, eye))      # forward, out of the lens
    x = normalize(cross(z, up))          # right (forward x up)
    y = cross(z, x)                      # down (forward x right); unit since z and x are orthonormal
    return [[x[0], y[0], z[0]],
            [x[1], y[1], z[1]],
            [x[2], y[2], z[2]]]


def quat_from_matrix(R):
    """Hamilton unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method), w >= 0."""
    m00, m01, m02 = R[0]
    m10, m11, m12 = R[1]
    m20, m21, m22 = R[2]
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return (w / n, x / n, y / n, z / n)


def project(R_world_cam, t_world_cam, p_world):
    """Pixel (u, v) of a world point for the undistorted pinhole camera, or None when behind it."""
    d = sub(p_world, t_world_cam)
    # p_cam = R^T (p_world - t): the rows of R^T are R's columns.
    pc = [sum(R_world_cam[r][c] * d[r] for r in range(3)) for c in range(3)]
    if pc[2] <= 1e-9:
        return None
    return (FX * pc[0] / pc[2] + CX, FY * pc[1] / pc[2] + CY)


# ------------------------------------------------------------------------------------------------
# Messages. Every field is set by name; quaternions are never built positionally.

def vec3(common_pb2, v):
    return common_pb2.Vec3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def pose(common_pb2, translation, q_wxyz=(1.0, 0.0, 0.0, 0.0)):
    w, x, y, z = q_wxyz
    return common_pb2.Pose(translation=vec3(common_pb2, translation),
                           rotation=common_pb2.Quat(qw=w, qx=x, qy=y, qz=z))


def make_camera(common_pb2):
    R = look_at_rotation(EYE, LOOK_AT)
    q = quat_from_matrix(R)
    camera = common_pb2.CameraModel(
        intrinsics=common_pb2.Intrinsics(width=WIDTH, height=HEIGHT, fx=FX, fy=FY, cx=CX, cy=CY),
        distortion=common_pb2.Distortion(k1=0.0, k2=0.0, p1=0.0, p2=0.0, k3=0.0),
        T_world_cam=pose(common_pb2, EYE, q),
        name="py_demo_cam")
    return camera, R


def decode_rle(runs, width, height):
    """Decodes alternating off/on runs (starting with off) over a width x height box, row-major.

    Returns (mask as a bytearray of 0/1 per pixel, number of on pixels).
    """
    area = width * height
    mask = bytearray(area)
    pos = 0
    on = False
    count = 0
    for run in runs:
        if pos + run > area:
            raise CheckError("rle_runs cover %d+ pixels, more than the %dx%d bbox" % (pos + run, width, height))
        if on:
            mask[pos:pos + run] = b"\x01" * run
            count += run
        pos += run
        on = not on
    return mask, count


def check_tight(mask, width, height, what):
    """The bbox is the tight box of the on pixels: each of its four edges holds an on pixel."""
    rows = [any(mask[r * width:(r + 1) * width]) for r in range(height)]
    cols = [any(mask[r * width + c] for r in range(height)) for c in range(width)]
    if not (rows[0] and rows[-1] and cols[0] and cols[-1]):
        raise CheckError("%s: the bbox is not tight around the decoded mask" % what)


def kind_name(anchor_pb2, kind):
    return anchor_pb2.AnchorKind.Name(kind)


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def emit(record):
    print(json.dumps(record, sort_keys=False), flush=True)


# ------------------------------------------------------------------------------------------------

def parse_args(argv):
    here = os.path.dirname(os.path.abspath(__file__))
    default_stubs = os.environ.get("SPACEVLA_PY_STUBS") or os.path.normpath(os.path.join(here, "..", "..", "build", "python"))
    p = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n"
               "  build/anchor_server/anchor_server --listen 127.0.0.1:50051 --db /tmp/anchors.db &\n"
               "  /usr/bin/python3 examples/python/anchor_client.py --server 127.0.0.1:50051 --out /tmp/frames\n")
    p.add_argument("--server", required=True, metavar="HOST:PORT",
                   help="address of the anchor server, e.g. 127.0.0.1:50051 (plaintext gRPC)")
    p.add_argument("--token", default=None,
                   help="bearer token: sent on every call as metadata 'authorization: Bearer <token>' "
                        "(needed when the server runs with --token)")
    p.add_argument("--scene", default="py_demo", metavar="NAME",
                   help="scene id to create; an existing scene of that name is deleted and recreated "
                        "(default: %(default)s)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="write the composited frame (anchors blended over a grey base frame) as "
                        "DIR/<scene>_composited.png; DIR is created if needed")
    p.add_argument("--stubs", default=default_stubs, metavar="DIR",
                   help="folder holding the generated Python stubs (spacevla/v1/*_pb2.py); "
                        "default: $SPACEVLA_PY_STUBS, else ../../build/python next to this script "
                        "(currently %(default)s)")
    return p.parse_args(argv)


def import_modules(stubs_dir):
    try:
        import grpc  # noqa: F401
    except ImportError as e:
        raise SystemExit("anchor_client: cannot import grpc (%s). Run with Debian's /usr/bin/python3 "
                         "(apt-get install python3-grpcio)." % e) from None
    sys.path.insert(0, stubs_dir)
    try:
        from spacevla.v1 import anchor_pb2, anchor_pb2_grpc, common_pb2
    except ImportError as e:
        raise SystemExit("anchor_client: cannot import the generated stubs from '%s' (%s). Build them with "
                         "`cmake --build build --target spacevla_python_stubs` or pass --stubs DIR."
                         % (stubs_dir, e)) from None
    return grpc, anchor_pb2, anchor_pb2_grpc, common_pb2


def run(args, grpc, anchor_pb2, anchor_pb2_grpc, common_pb2):
    metadata = (("authorization", "Bearer " + args.token),) if args.token else None

    channel = grpc.insecure_channel(args.server)
    stub = anchor_pb2_grpc.AnchorServiceStub(channel)

    def call(name, request):
        return getattr(stub, name)(request, timeout=DEADLINE_S, metadata=metadata)

    # (1) The scene: table at the world origin, mug and pot standing on it.
    objects = [
        anchor_pb2.SceneObject(object_id="table", asset="table", T_world_object=pose(common_pb2, (0.0, 0.0, 0.0))),
        anchor_pb2.SceneObject(object_id="mug", asset="mug", T_world_object=pose(common_pb2, MUG_POS)),
        anchor_pb2.SceneObject(object_id="pot", asset="pot", T_world_object=pose(common_pb2, POT_POS)),
    ]
    create_scene = anchor_pb2.CreateSceneRequest(scene_id=args.scene, objects=objects)
    try:
        scene = call("CreateScene", create_scene)
    except grpc.RpcError as e:
        if e.code() != grpc.StatusCode.ALREADY_EXISTS:
            raise
        log("scene '%s' already exists: deleting and recreating it" % args.scene)
        call("DeleteScene", anchor_pb2.DeleteSceneRequest(scene_id=args.scene))
        scene = call("CreateScene", create_scene)
    log("created scene '%s' with objects %s" % (scene.scene_id, [o.object_id for o in scene.objects]))

    # (2) Anchors by world rays: GRASP on the mug handle (ray along -x at the grasp point's height),
    # PLACE on the table top (ray straight down).
    hx = MUG_POS[0] + MUG_HANDLE_GRASP[0]
    grasp = call("CreateAnchor", anchor_pb2.CreateAnchorRequest(
        scene_id=args.scene, kind=anchor_pb2.GRASP, radius_m=0.02, author="anchor_client.py",
        ray=anchor_pb2.RayPlacement(origin_world=vec3(common_pb2, (hx + 0.3, MUG_POS[1], MUG_POS[2] + MUG_HANDLE_GRASP[2])),
                                    direction_world=vec3(common_pb2, (-1.0, 0.0, 0.0)))))
    place = call("CreateAnchor", anchor_pb2.CreateAnchorRequest(
        scene_id=args.scene, kind=anchor_pb2.PLACE, radius_m=PLACE_RADIUS_M, author="anchor_client.py",
        ray=anchor_pb2.RayPlacement(origin_world=vec3(common_pb2, (PLACE_XY[0], PLACE_XY[1], 1.0)),
                                    direction_world=vec3(common_pb2, (0.0, 0.0, -1.0)))))
    for a in (grasp, place):
        log("created %s anchor %s on '%s' at p_world (%.4f, %.4f, %.4f)" % (
            kind_name(anchor_pb2, a.kind), a.anchor_id, a.parent_object_id or "<world>",
            a.p_world.x, a.p_world.y, a.p_world.z))
    if grasp.parent_object_id != "mug":
        raise CheckError("the grasp ray hit '%s', expected the mug handle" % grasp.parent_object_id)
    if place.parent_object_id != "table":
        raise CheckError("the place ray hit '%s', expected the table" % place.parent_object_id)

    # (3) Masks for one camera, composited over a uniform grey frame.
    camera, R_world_cam = make_camera(common_pb2)
    base = common_pb2.Image(width=WIDTH, height=HEIGHT, encoding=common_pb2.Image.RAW_RGB8,
                            data=bytes([BASE_GREY]) * (WIDTH * HEIGHT * 3))
    reply = call("RenderMasks", anchor_pb2.RenderMasksRequest(
        scene_id=args.scene, camera=camera, mode=anchor_pb2.DECAL, mask_encoding=anchor_pb2.RLE,
        rgb=base, overlay_encoding=common_pb2.Image.PNG))

    # (4) Decode and check every mask, one JSON line each.
    expected = {grasp.anchor_id: grasp, place.anchor_id: place}
    if sorted(m.anchor_id for m in reply.masks) != sorted(expected):
        raise CheckError("RenderMasks returned masks for %s, expected %s"
                         % (sorted(m.anchor_id for m in reply.masks), sorted(expected)))
    for m in reply.masks:
        b = m.bbox
        what = "mask of %s" % m.anchor_id
        if b.x + b.width > WIDTH or b.y + b.height > HEIGHT:
            raise CheckError("%s: bbox %s leaves the %dx%d image" % (what, (b.x, b.y, b.width, b.height), WIDTH, HEIGHT))
        if m.pixel_count == 0:
            if m.rle_runs:
                raise CheckError("%s: empty mask with rle_runs" % what)
        else:
            mask, on = decode_rle(m.rle_runs, b.width, b.height)
            if on != m.pixel_count:
                raise CheckError("%s: decoded %d on pixels, pixel_count says %d" % (what, on, m.pixel_count))
            check_tight(mask, b.width, b.height, what)
        # The server's projected anchor centre must match this client's own pinhole projection of the
        # anchor's world position: that checks the look-at and the quaternion convention end to end.
        a = expected[m.anchor_id]
        uv = project(R_world_cam, EYE, (a.p_world.x, a.p_world.y, a.p_world.z))
        if uv is None or not m.centre_in_front:
            raise CheckError("%s: anchor is behind the camera" % what)
        if abs(uv[0] - m.centre_u) > 0.5 or abs(uv[1] - m.centre_v) > 0.5:
            raise CheckError("%s: server projects the anchor to (%.2f, %.2f), this client to (%.2f, %.2f)"
                             % (what, m.centre_u, m.centre_v, uv[0], uv[1]))
        emit({"record": "mask", "anchor_id": m.anchor_id, "kind": kind_name(anchor_pb2, m.kind),
              "pixel_count": m.pixel_count,
              "bbox": {"x": b.x, "y": b.y, "width": b.width, "height": b.height},
              "visible_fraction": round(m.visible_fraction, 6), "occluded": m.occluded,
              "centre_uv": [round(m.centre_u, 3), round(m.centre_v, 3)]})

    if args.out:
        img = reply.composited
        if img.encoding != common_pb2.Image.PNG or not img.data.startswith(PNG_MAGIC):
            raise CheckError("the composited frame is not a PNG (encoding %s)" % common_pb2.Image.Encoding.Name(img.encoding))
        os.makedirs(args.out, exist_ok=True)
        path = os.path.join(args.out, "%s_composited.png" % args.scene)
        with open(path, "wb") as f:
            f.write(img.data)
        log("wrote %s (%dx%d, %d bytes)" % (path, img.width, img.height, len(img.data)))
        emit({"record": "frame", "path": path, "width": img.width, "height": img.height, "bytes": len(img.data)})

    # (5) The scene's anchors as stored.
    listed = call("ListAnchors", anchor_pb2.ListAnchorsRequest(scene_id=args.scene))
    for a in listed.anchors:
        t, q = a.T_parent_anchor.translation, a.T_parent_anchor.rotation
        emit({"record": "anchor", "anchor_id": a.anchor_id, "kind": kind_name(anchor_pb2, a.kind),
              "parent_object_id": a.parent_object_id, "radius_m": a.radius_m, "active": a.active,
              "retired": a.retired,
              "T_parent_anchor": {"translation": [round(t.x, 6), round(t.y, 6), round(t.z, 6)],
                                  "rotation": {"qw": round(q.qw, 6), "qx": round(q.qx, 6),
                                               "qy": round(q.qy, 6), "qz": round(q.qz, 6)}},
              "p_world": [round(a.p_world.x, 6), round(a.p_world.y, 6), round(a.p_world.z, 6)]})
    if len(listed.anchors) != 2:
        raise CheckError("ListAnchors returned %d anchors, expected 2" % len(listed.anchors))
    channel.close()


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    grpc, anchor_pb2, anchor_pb2_grpc, common_pb2 = import_modules(args.stubs)
    try:
        run(args, grpc, anchor_pb2, anchor_pb2_grpc, common_pb2)
    except grpc.RpcError as e:
        # Channel-level failures (e.g. no server listening) also arrive here, as UNAVAILABLE.
        print("anchor_client: gRPC error: %s: %s" % (e.code().name, e.details()), file=sys.stderr)
        return 2
    except CheckError as e:
        print("anchor_client: check failed: %s" % e, file=sys.stderr)
        return 3
    log("done")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except SystemExit as e:
        if isinstance(e.code, str):  # import failures: a message, status 4
            print(e.code, file=sys.stderr)
            sys.exit(4)
        raise
