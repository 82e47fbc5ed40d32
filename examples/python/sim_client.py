#!/usr/bin/python3
"""SpaceVLA example remote client for spacevla.v1.SimService: drives one whole episode.

Resets the simulator (seed, object, camera motion, image size), then runs a tiny closed-loop
"policy" written in Python, in the place where a VLA would sit: every step it reads the Observation
(robot state and episode info only, as a VLA-side client gets them) and sends a 7-DoF incremental
action. The policy is a proportional controller that moves the tool centre point (tcp) to a point
HOVER_M above the PLACE anchor (EpisodeInfo.p_world_place) and holds it there with the gripper open.
The episode ends when events.done (placed, dropped or the 30 s time limit) or after --steps steps.
Every RGB frame is decoded (RAW_RGB8, width * height * 3 bytes) and its mean colour reported, so a
broken image is caught.

Action convention (common.proto): 7 floats [dx dy dz droll dpitch dyaw gripper]; translation deltas in
metres in the world frame (the server clamps each to 0.05 m), rotation deltas in radians, gripper 0
closed / 1 open; one Step is 0.1 s of simulated time (10 Hz control).

Output: one progress line per step (step, time, p_world_tcp, distance to the goal, events); with
--json these go to stderr and stdout holds a single JSON summary object instead. Exit status: 0 on
success, 2 on a gRPC error (status code and details printed), 3 when a reply fails a client-side
check, 4 when grpc or the generated stubs cannot be imported.

Needs Debian's python3-grpcio and python3-protobuf: run it with /usr/bin/python3. Only the standard
library, grpc and the generated stubs (build target spacevla_python_stubs) are used (no numpy).
"""

import argparse
import array
import json
import math
import os
import struct
import sys
import time
import zlib

DEADLINE_S = 30.0          # per call; a Reset loads the scene and renders (about 1 s on a CPU)

# The policy. World frame: z up, the table top at z = 0.
HOVER_M = 0.10             # hover this far above the place anchor centre
GAIN = 0.8                 # proportional gain: commanded delta = GAIN * position error (per step)
MAX_DELTA_M = 0.05         # the server's per-component clamp; clamping here too keeps the motion straight
XY_FIRST_M = 0.02          # keep the start height until the tcp is within this of the goal in x-y
GRIPPER_OPEN = 1.0

CAMERA_MOTIONS = ("static", "orbit", "jitter")


class CheckError(Exception):
    """A reply that does not match what the client expects."""


def log(msg):
    print(msg, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------------------------
# Reading the Observation (plain tuples, no numpy).

def xyz(v):
    """common.Vec3 -> (x, y, z)."""
    return (v.x, v.y, v.z)


def wxyz(q):
    """common.Quat -> (qw, qx, qy, qz); the fields are named, never positional."""
    return (q.qw, q.qx, q.qy, q.qz)


def distance(a, b):
    return math.sqrt(sum((a[i] - b[i]) ** 2 for i in range(3)))


def rounded(values, digits=6):
    return [round(v, digits) for v in values]


def rgb_stats(image, common_pb2, full=False):
    """Per-channel mean (and with full=True stddev, min, max) of a RAW_RGB8 image, in 0..255."""
    if image.encoding != common_pb2.Image.RAW_RGB8:
        raise CheckError("rgb encoding is %s, expected RAW_RGB8" % common_pb2.Image.Encoding.Name(image.encoding))
    n = image.width * image.height
    if n == 0 or len(image.data) != n * 3:
        raise CheckError("rgb holds %d bytes, expected width*height*3 = %d*%d*3 = %d"
                         % (len(image.data), image.width, image.height, n * 3))
    channels = [image.data[c::3] for c in range(3)]  # interleaved R G B, row-major
    stats = {"mean": [round(sum(ch) / n, 3) for ch in channels]}
    if full:
        stats["std"] = [round(math.sqrt(max(0.0, sum(v * v for v in ch) / n - (sum(ch) / n) ** 2)), 3)
                        for ch in channels]
        stats["min"] = [min(ch) for ch in channels]
        stats["max"] = [max(ch) for ch in channels]
    return stats


def depth_stats(image, common_pb2):
    """Range of the finite, positive depths (metres along the optical axis) of a RAW_DEPTH32F image."""
    if image.encoding != common_pb2.Image.RAW_DEPTH32F:
        raise CheckError("depth encoding is %s, expected RAW_DEPTH32F" % common_pb2.Image.Encoding.Name(image.encoding))
    n = image.width * image.height
    if len(image.data) != n * 4:
        raise CheckError("depth holds %d bytes, expected width*height*4 = %d" % (len(image.data), n * 4))
    depth_m = array.array("f")
    depth_m.frombytes(image.data)
    if sys.byteorder != "little":  # the server writes native little-endian floats
        depth_m.byteswap()
    valid = [d for d in depth_m if math.isfinite(d) and d > 0.0]
    if not valid:
        return {"valid_fraction": 0.0}
    return {"valid_fraction": round(len(valid) / n, 4), "min_m": round(min(valid), 4),
            "max_m": round(max(valid), 4), "mean_m": round(sum(valid) / len(valid), 4)}


def summarize(obs, common_pb2):
    """The parts of one Observation the summary reports (and the test checks)."""
    k = obs.camera.intrinsics
    T_world_cam = obs.camera.T_world_cam
    T_world_tcp = obs.robot.T_world_tcp
    out = {
        "step_index": obs.step_index,
        "time_s": round(obs.time_s, 6),
        "rgb": dict(width=obs.rgb.width, height=obs.rgb.height, **rgb_stats(obs.rgb, common_pb2, full=True)),
        "camera": {"name": obs.camera.name,
                   "intrinsics": {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy,
                                  "cx": k.cx, "cy": k.cy},
                   "p_world_cam": rounded(xyz(T_world_cam.translation)),
                   "q_world_cam": rounded(wxyz(T_world_cam.rotation))},
        "objects": [{"object_id": o.object_id,
                     "p_world_object": list(xyz(o.T_world_object.translation)),   # unrounded: compared exactly
                     "q_world_object": list(wxyz(o.T_world_object.rotation))} for o in obs.objects],
        "robot": {"p_world_tcp": rounded(xyz(T_world_tcp.translation)),
                  "q_world_tcp": rounded(wxyz(T_world_tcp.rotation)),
                  "gripper_opening": round(obs.robot.gripper_opening, 4),
                  "joint_positions_rad": rounded(obs.robot.joint_positions_rad)},
        "events": events_dict(obs.events),
    }
    if obs.HasField("depth"):
        out["depth"] = dict(width=obs.depth.width, height=obs.depth.height, **depth_stats(obs.depth, common_pb2))
    return out


def events_dict(e):
    return {"grasped": e.grasped, "grasp_success": e.grasp_success, "grasp_done": e.grasp_done,
            "released": e.released, "placed": e.placed, "place_success": e.place_success,
            "dropped": e.dropped, "timed_out": e.timed_out, "done": e.done}


def true_events(e):
    return [name for name, on in events_dict(e).items() if on]


# ------------------------------------------------------------------------------------------------
# Saving frames: a minimal PNG writer (8-bit RGB, no filtering) on zlib.

def write_png(path, width, height, rgb_bytes):
    row = width * 3
    raw = b"".join(b"\x00" + rgb_bytes[r * row:(r + 1) * row] for r in range(height))  # filter 0 per row

    def chunk(kind, payload):
        return (struct.pack(">I", len(payload)) + kind + payload
                + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8 bit, colour type 2 (RGB)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 6))
                + chunk(b"IEND", b""))


# ------------------------------------------------------------------------------------------------
# The policy: only what a VLA-side client gets from the Observation.

def policy(obs, p_world_goal, z_start_m):
    """7-DoF action moving the tcp towards p_world_goal: x-y first at the start height, then down.

    Going over first and down second keeps the gripper well above the object on the way.
    """
    p_world_tcp = xyz(obs.robot.T_world_tcp.translation)
    xy_error_m = math.hypot(p_world_goal[0] - p_world_tcp[0], p_world_goal[1] - p_world_tcp[1])
    z_target_m = p_world_goal[2] if xy_error_m < XY_FIRST_M else max(z_start_m, p_world_goal[2])
    p_world_target = (p_world_goal[0], p_world_goal[1], z_target_m)
    delta_world_m = [max(-MAX_DELTA_M, min(MAX_DELTA_M, GAIN * (p_world_target[i] - p_world_tcp[i])))
                     for i in range(3)]
    return delta_world_m + [0.0, 0.0, 0.0, GRIPPER_OPEN]   # no rotation, gripper open


# ------------------------------------------------------------------------------------------------

def parse_args(argv):
    here = os.path.dirname(os.path.abspath(__file__))
    default_stubs = os.environ.get("SPACEVLA_PY_STUBS") or os.path.normpath(os.path.join(here, "..", "..", "build", "python"))
    p = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n"
               "  build/sim_backend/service/sim_server --listen 127.0.0.1:50052 --assets assets &\n"
               "  /usr/bin/python3 examples/python/sim_client.py --server 127.0.0.1:50052 --seed 7 --out /tmp/frames\n")
    p.add_argument("--server", required=True, metavar="HOST:PORT",
                   help="address of the sim server, e.g. 127.0.0.1:50052 (plaintext gRPC)")
    p.add_argument("--seed", type=int, default=1, help="episode seed (episodes are deterministic per seed; default %(default)s)")
    p.add_argument("--object", default="", help="mug, pot, thermos or saucepan; default: chosen by the seed")
    p.add_argument("--camera", choices=CAMERA_MOTIONS, default="static", help="camera motion (default %(default)s)")
    p.add_argument("--width", type=int, default=224, help="image width in pixels (default %(default)s)")
    p.add_argument("--height", type=int, default=224, help="image height in pixels (default %(default)s)")
    p.add_argument("--depth", action="store_true", help="also request the depth image and report its range")
    p.add_argument("--steps", type=int, default=300,
                   help="at most this many Step calls; the episode ends earlier on events.done "
                        "(it times out after 300 steps = 30 s; default %(default)s)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="save the first frame, every 50th and the last as DIR/step_NNNN.png (created if needed)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary on stdout (progress lines go to stderr)")
    p.add_argument("--probe-bad-actions", action="store_true",
                   help="after the first step, send two malformed actions (6 values; a NaN) and record "
                        "the INVALID_ARGUMENT replies: a bad action changes nothing and the episode goes on")
    p.add_argument("--stubs", default=default_stubs, metavar="DIR",
                   help="folder holding the generated Python stubs (spacevla/v1/*_pb2.py); "
                        "default: $SPACEVLA_PY_STUBS, else ../../build/python next to this script "
                        "(currently %(default)s)")
    args = p.parse_args(argv)
    if args.steps < 0:
        p.error("--steps must be >= 0")
    return args


def import_modules(stubs_dir):
    try:
        import grpc  # noqa: F401
    except ImportError as e:
        raise SystemExit("sim_client: cannot import grpc (%s). Run with Debian's /usr/bin/python3 "
                         "(apt-get install python3-grpcio)." % e) from None
    sys.path.insert(0, stubs_dir)
    try:
        from spacevla.v1 import common_pb2, sim_pb2, sim_pb2_grpc
    except ImportError as e:
        raise SystemExit("sim_client: cannot import the generated stubs from '%s' (%s). Build them with "
                         "`cmake --build build --target spacevla_python_stubs` or pass --stubs DIR."
                         % (stubs_dir, e)) from None
    return grpc, common_pb2, sim_pb2, sim_pb2_grpc


def probe_bad_actions(grpc, common_pb2, sim_pb2, stub, step_index_before):
    """Sends malformed actions; each must fail with INVALID_ARGUMENT and leave the episode as it was."""
    results = []
    for label, values in (("six_values", [0.0] * 6), ("nan_dz", [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0, 1.0])):
        try:
            stub.Step(sim_pb2.StepRequest(action=common_pb2.Action(values=values)), timeout=DEADLINE_S)
            results.append({"action": label, "code": "OK", "details": ""})
        except grpc.RpcError as e:
            if e.code() != grpc.StatusCode.INVALID_ARGUMENT:
                raise
            results.append({"action": label, "code": e.code().name, "details": e.details()})
            log("bad action %s: %s: %s" % (label, e.code().name, e.details()))
    # GetObservation re-reads the current state without stepping.
    obs = stub.GetObservation(sim_pb2.GetObservationRequest(), timeout=DEADLINE_S)
    return {"step_index_before": step_index_before, "step_index_after": obs.step_index, "replies": results}


def run(args, grpc, common_pb2, sim_pb2, sim_pb2_grpc):
    channel = grpc.insecure_channel(args.server, options=[("grpc.max_receive_message_length", 64 << 20)])
    stub = sim_pb2_grpc.SimServiceStub(channel)
    progress = log if args.json else print

    motion = {"static": sim_pb2.STATIC, "orbit": sim_pb2.ORBIT, "jitter": sim_pb2.JITTER}[args.camera]
    t0 = time.monotonic()
    obs = stub.Reset(sim_pb2.ResetRequest(seed=args.seed, object=args.object, camera_motion=motion,
                                          image_width=args.width, image_height=args.height,
                                          want_depth=args.depth), timeout=DEADLINE_S)
    reset_s = time.monotonic() - t0

    # The episode's anchors, fixed at Reset. The goal: HOVER_M above the place anchor centre.
    ep = obs.episode
    p_world_place = xyz(ep.p_world_place)
    p_world_goal = (p_world_place[0], p_world_place[1], p_world_place[2] + HOVER_M)
    z_start_m = obs.robot.T_world_tcp.translation.z
    progress("episode: seed %d, object %s (%s), place anchor at p_world (%.3f, %.3f, %.3f) r %.3f m, "
             "goal p_world (%.3f, %.3f, %.3f), camera %s, reset %.2f s"
             % (ep.seed, ep.object, ep.grasp_affordance, p_world_place[0], p_world_place[1], p_world_place[2],
                ep.place_radius_m, p_world_goal[0], p_world_goal[1], p_world_goal[2], args.camera, reset_s))
    if (obs.rgb.width, obs.rgb.height) != (args.width, args.height):
        raise CheckError("asked for %dx%d images, got %dx%d" % (args.width, args.height, obs.rgb.width, obs.rgb.height))

    if args.out:
        os.makedirs(args.out, exist_ok=True)
    frames = []

    def save_frame(o):
        if args.out and not (frames and frames[-1].endswith("step_%04d.png" % o.step_index)):
            path = os.path.join(args.out, "step_%04d.png" % o.step_index)
            write_png(path, o.rgb.width, o.rgb.height, o.rgb.data)
            frames.append(path)

    first = summarize(obs, common_pb2)
    save_frame(obs)
    steps = []
    bad_actions = None
    converged_step = None
    step_s = 0.0
    for _ in range(args.steps):
        if obs.events.done:
            break
        action = policy(obs, p_world_goal, z_start_m)
        t0 = time.monotonic()
        obs = stub.Step(sim_pb2.StepRequest(action=common_pb2.Action(values=action)), timeout=DEADLINE_S)
        step_s += time.monotonic() - t0

        p_world_tcp = xyz(obs.robot.T_world_tcp.translation)
        dist_m = distance(p_world_tcp, p_world_goal)
        if dist_m < 0.01 and converged_step is None:
            converged_step = obs.step_index
        mean_rgb = rgb_stats(obs.rgb, common_pb2)["mean"]  # decodes every frame: a broken image fails here
        events = true_events(obs.events)
        steps.append({"step_index": obs.step_index, "time_s": round(obs.time_s, 6),
                      "p_world_tcp": rounded(p_world_tcp), "dist_to_goal_m": round(dist_m, 5),
                      "mean_rgb": mean_rgb, "events": events})
        progress("step %3d  t %5.1f s  p_world_tcp (%6.3f, %6.3f, %6.3f)  to goal %.4f m  rgb mean (%5.1f, %5.1f, %5.1f)  %s"
                 % (obs.step_index, obs.time_s, p_world_tcp[0], p_world_tcp[1], p_world_tcp[2], dist_m,
                    mean_rgb[0], mean_rgb[1], mean_rgb[2], " ".join(events)))
        if obs.step_index % 50 == 0:
            save_frame(obs)
        if args.probe_bad_actions and bad_actions is None:
            bad_actions = probe_bad_actions(grpc, common_pb2, sim_pb2, stub, obs.step_index)

    save_frame(obs)  # the last frame (once)
    last = summarize(obs, common_pb2)
    final_dist_m = distance(xyz(obs.robot.T_world_tcp.translation), p_world_goal)
    # The hover policy never touches the object: it should still stand where Reset put it.
    object_moved_m = distance(first["objects"][0]["p_world_object"], xyz(obs.objects[0].T_world_object.translation))
    progress("end: %d steps, t %.1f s, tcp %.4f m from the goal (first within 1 cm at step %s), object moved "
             "%.4f m, events: %s, %.1f ms per Step over gRPC"
             % (len(steps), obs.time_s, final_dist_m, converged_step, object_moved_m,
                " ".join(true_events(obs.events)) or "none", 1000.0 * step_s / max(1, len(steps))))
    channel.close()

    if args.json:
        summary = {
            "request": {"seed": args.seed, "object": args.object, "camera": args.camera,
                        "width": args.width, "height": args.height, "depth": args.depth, "steps": args.steps},
            "episode": {"object": ep.object, "grasp_affordance": ep.grasp_affordance, "seed": ep.seed,
                        "p_world_place": list(p_world_place), "place_radius_m": ep.place_radius_m,
                        "grasp_radius_m": ep.grasp_radius_m,
                        "T_object_grasp": {"translation": rounded(xyz(ep.T_object_grasp.translation)),
                                           "rotation": rounded(wxyz(ep.T_object_grasp.rotation))}},
            "p_world_goal": rounded(p_world_goal),
            "first": first,
            "last": last,
            "steps": steps,
            "converged_step": converged_step,
            "final_dist_to_goal_m": round(final_dist_m, 6),
            "object_moved_m": round(object_moved_m, 6),
            "bad_actions": bad_actions,
            "frames": frames,
            "timing": {"reset_s": round(reset_s, 4), "step_mean_s": round(step_s / max(1, len(steps)), 5)},
        }
        print(json.dumps(summary), flush=True)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    grpc, common_pb2, sim_pb2, sim_pb2_grpc = import_modules(args.stubs)
    try:
        run(args, grpc, common_pb2, sim_pb2, sim_pb2_grpc)
    except grpc.RpcError as e:
        # Channel-level failures (e.g. no server listening) also arrive here, as UNAVAILABLE.
        print("sim_client: gRPC error: %s: %s" % (e.code().name, e.details()), file=sys.stderr)
        return 2
    except CheckError as e:
        print("sim_client: check failed: %s" % e, file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except SystemExit as e:
        if isinstance(e.code, str):  # import failures: a message, status 4
            print(e.code, file=sys.stderr)
            sys.exit(4)
        raise
