#!/usr/bin/python3
"""Runs examples/python/sim_client.py against a live sim_server process and checks the values it reports.

Registered as the ctest `python_sim_client` (tests/python/CMakeLists.txt). Any failed check makes it
exit non-zero. Run by hand:

  SPACEVLA_PY_STUBS=build/python /usr/bin/python3 tests/python/run_sim_client_test.py \
      --server-bin build/sim_backend/service/sim_server \
      --client examples/python/sim_client.py --assets assets
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import server_process
from server_process import TestFailure, check

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
CLIENT_TIMEOUT_S = 90
STEP_S = 0.1              # 10 Hz control
EPISODE_STEPS = 300       # the 30 s time limit
FULL_EPISODE_BUDGET_S = 40.0


def Server(binary, assets):
    """A sim_server child process on 127.0.0.1 with a free port."""
    return server_process.Server("sim_server", [binary, "--listen", "127.0.0.1:0", "--assets", assets])


def run_client(args, server, client_args):
    """Runs the client with --json; returns (summary dict, wall seconds)."""
    cmd = [sys.executable, args.client, "--server", server.address, "--json"] + client_args
    print("$ " + " ".join(cmd), flush=True)
    t0 = time.monotonic()
    try:
        r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=CLIENT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise TestFailure("sim_client.py did not finish within %d s" % CLIENT_TIMEOUT_S) from None
    wall_s = time.monotonic() - t0
    # The per-step lines are long; show the head and the tail of the progress log.
    err = r.stderr.splitlines()
    shown = err if len(err) <= 16 else err[:8] + ["  ... (%d lines)" % (len(err) - 14)] + err[-6:]
    print("\n".join(shown), flush=True)
    check(r.returncode == 0, "sim_client.py %s exited with %d" % (" ".join(client_args), r.returncode))
    lines = [line for line in r.stdout.splitlines() if line.strip()]
    check(len(lines) == 1, "expected one JSON line on stdout, got %d" % len(lines))
    try:
        summary = json.loads(lines[0])
    except json.JSONDecodeError as e:
        raise TestFailure("client stdout is not JSON (%s): %r" % (e, lines[0][:200])) from None
    print("  -> %d steps in %.1f s (%.1f ms per Step over gRPC, reset %.2f s)"
          % (len(summary["steps"]), wall_s, 1000 * summary["timing"]["step_mean_s"], summary["timing"]["reset_s"]),
          flush=True)
    return summary, wall_s


def close(a, b, tol):
    return all(abs(x - y) <= tol for x, y in zip(a, b)) and len(a) == len(b)


# ------------------------------------------------------------------------------------------------
# Checks on one summary.

def check_image(obs, width, height, what):
    rgb = obs["rgb"]
    check((rgb["width"], rgb["height"]) == (width, height),
          "%s: rgb is %dx%d, asked for %dx%d" % (what, rgb["width"], rgb["height"], width, height))
    # Not blank: a rendered tabletop has texture and contrast in every channel.
    check(max(rgb["std"]) > 10.0, "%s: rgb channel stddevs %s: the image is (nearly) uniform" % (what, rgb["std"]))
    ranges = [hi - lo for lo, hi in zip(rgb["min"], rgb["max"])]
    check(min(ranges) > 40, "%s: rgb channel ranges %s: too little contrast" % (what, ranges))
    check(all(10.0 < m < 245.0 for m in rgb["mean"]), "%s: rgb channel means %s: black or white" % (what, rgb["mean"]))
    # The camera model describes this image: same size, principal point at the centre, square pixels.
    k = obs["camera"]["intrinsics"]
    check((k["width"], k["height"]) == (width, height),
          "%s: intrinsics are for %dx%d, image is %dx%d" % (what, k["width"], k["height"], width, height))
    check(abs(k["cx"] - (width - 1) / 2.0) < 1e-6 and abs(k["cy"] - (height - 1) / 2.0) < 1e-6,
          "%s: principal point (%g, %g) is not the centre of a %dx%d image" % (what, k["cx"], k["cy"], width, height))
    check(k["fx"] > 0 and abs(k["fx"] - k["fy"]) < 1e-9, "%s: fx %g, fy %g" % (what, k["fx"], k["fy"]))
    fovy_deg = math.degrees(2 * math.atan(height / 2.0 / k["fy"]))
    check(20.0 < fovy_deg < 90.0, "%s: vertical field of view %.1f deg" % (what, fovy_deg))
    q = obs["camera"]["q_world_cam"]
    check(abs(math.sqrt(sum(v * v for v in q)) - 1.0) < 1e-5, "%s: camera quaternion %s is not unit" % (what, q))


def check_episode_info(s, what):
    ep = s["episode"]
    x, y, z = ep["p_world_place"]
    check(abs(z) < 1e-3, "%s: place anchor z %.4f is not on the table top (z = 0)" % (what, z))
    check(0.2 <= x <= 0.4 and -0.2 <= y <= 0.2, "%s: place anchor x-y (%.3f, %.3f) outside [0.2, 0.4] x [-0.2, 0.2]"
          % (what, x, y))
    check(ep["place_radius_m"] > 0 and ep["grasp_radius_m"] > 0, "%s: anchor radii %s" % (what, ep))
    check(ep["object"] in ("mug", "pot", "thermos", "saucepan"), "%s: object %r" % (what, ep["object"]))
    check(ep["seed"] == s["request"]["seed"], "%s: episode seed %s, asked for %s" % (what, ep["seed"], s["request"]["seed"]))
    if s["request"]["object"]:
        check(ep["object"] == s["request"]["object"], "%s: object %s, asked for %s" % (what, ep["object"], s["request"]["object"]))
    objects = s["first"]["objects"]
    check([o["object_id"] for o in objects] == [ep["object"]], "%s: observed objects %s" % (what, objects))
    oz = objects[0]["p_world_object"][2]
    check(-1e-3 < oz < 0.01, "%s: object starts at z %.4f, not standing on the table" % (what, oz))
    check(s["p_world_goal"] == [round(v, 6) for v in (x, y, z + 0.10)], "%s: goal %s is not 10 cm above the place anchor"
          % (what, s["p_world_goal"]))


def check_steps(s, n_expected, what):
    """step_index counts 1, 2, ... and time_s advances 0.1 s per step, from 0 at Reset."""
    check(s["first"]["step_index"] == 0 and s["first"]["time_s"] == 0.0,
          "%s: first observation has step_index %d, time_s %g" % (what, s["first"]["step_index"], s["first"]["time_s"]))
    steps = s["steps"]
    allowed = n_expected if isinstance(n_expected, tuple) else (n_expected,)
    check(len(steps) in allowed, "%s: %d steps, expected %s" % (what, len(steps), " or ".join(map(str, allowed))))
    for i, st in enumerate(steps, start=1):
        check(st["step_index"] == i, "%s: step %d reports step_index %d" % (what, i, st["step_index"]))
        check(abs(st["time_s"] - STEP_S * i) < 1e-6, "%s: step %d reports time_s %.6f, expected %.1f" % (what, i, st["time_s"], STEP_S * i))
        check(all(5.0 < m < 250.0 for m in st["mean_rgb"]), "%s: step %d mean colour %s" % (what, i, st["mean_rgb"]))
    if steps:
        check(s["last"]["step_index"] == steps[-1]["step_index"], "%s: last observation is not the last step" % what)


def check_converged(s, what):
    check(s["converged_step"] is not None, "%s: the tcp never came within 1 cm of the goal" % what)
    check(s["final_dist_to_goal_m"] < 0.01, "%s: the tcp ends %.4f m from the goal %s (last p_world_tcp %s)"
          % (what, s["final_dist_to_goal_m"], s["p_world_goal"], s["last"]["robot"]["p_world_tcp"]))
    # Once there, it holds: every later step stays within 1 cm.
    later = [st for st in s["steps"] if st["step_index"] >= s["converged_step"]]
    worst = max(st["dist_to_goal_m"] for st in later)
    check(worst < 0.01, "%s: after converging at step %d the tcp drifted to %.4f m" % (what, s["converged_step"], worst))
    # The hover never touches the object, so it must still stand where Reset put it.
    check(s["object_moved_m"] < 0.01, "%s: the object moved %.4f m while the robot hovered (from %s to %s)"
          % (what, s["object_moved_m"], s["first"]["objects"][0]["p_world_object"],
             s["last"]["objects"][0]["p_world_object"]))
    check(s["last"]["robot"]["gripper_opening"] > 0.9, "%s: gripper opening %.3f, the policy keeps it open"
          % (what, s["last"]["robot"]["gripper_opening"]))


def check_pngs(s, width, height, what):
    check(len(s["frames"]) >= 2, "%s: expected the first and last frames saved, got %s" % (what, s["frames"]))
    for path in s["frames"]:
        check(os.path.isfile(path), "%s: no PNG at %s" % (what, path))
        with open(path, "rb") as f:
            data = f.read()
        check(data.startswith(PNG_MAGIC) and data[12:16] == b"IHDR", "%s: %s is not a PNG" % (what, path))
        size = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
        check(size == (width, height), "%s: %s is %dx%d, expected %dx%d" % (what, path, size[0], size[1], width, height))


# ------------------------------------------------------------------------------------------------

def check_before_reset(server):
    """Raw gRPC on a fresh server: Step and GetObservation before any Reset fail with FAILED_PRECONDITION."""
    import grpc
    sys.path.insert(0, os.environ["SPACEVLA_PY_STUBS"])
    from spacevla.v1 import common_pb2, sim_pb2, sim_pb2_grpc
    with grpc.insecure_channel(server.address) as channel:
        stub = sim_pb2_grpc.SimServiceStub(channel)
        for name, request in (("Step", sim_pb2.StepRequest(action=common_pb2.Action(values=[0, 0, 0, 0, 0, 0, 1]))),
                              ("GetObservation", sim_pb2.GetObservationRequest())):
            try:
                getattr(stub, name)(request, timeout=10)
                raise TestFailure("%s before Reset succeeded" % name)
            except grpc.RpcError as e:
                print("  %s before Reset: %s: %s" % (name, e.code().name, e.details()), flush=True)
                check(e.code() == grpc.StatusCode.FAILED_PRECONDITION,
                      "%s before Reset gave %s, expected FAILED_PRECONDITION" % (name, e.code().name))
                check("Reset" in e.details(), "%s before Reset: message %r does not mention Reset" % (name, e.details()))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--server-bin", required=True, help="path of the sim_server binary")
    p.add_argument("--client", required=True, help="path of examples/python/sim_client.py")
    p.add_argument("--assets", required=True, help="asset folder for the server")
    args = p.parse_args()
    check(os.environ.get("SPACEVLA_PY_STUBS"), "set SPACEVLA_PY_STUBS to the generated stubs folder")

    server = None
    try:
        with tempfile.TemporaryDirectory(prefix="spacevla_simclient_") as tmp:
            server = Server(args.server_bin, args.assets)

            # 1. No episode yet.
            check_before_reset(server)

            # 2. A short episode at a non-default size with depth, frames and two bad actions after step 1.
            w, h = 160, 120
            out_dir = os.path.join(tmp, "frames")
            s, _ = run_client(args, server, ["--seed", "7", "--camera", "static", "--width", str(w), "--height", str(h),
                                             "--depth", "--steps", "40", "--out", out_dir, "--probe-bad-actions"])
            what = "seed 7"
            check_episode_info(s, what)
            check_steps(s, 40, what)
            check_converged(s, what)
            check_image(s["first"], w, h, what + " first frame")
            check_image(s["last"], w, h, what + " last frame")
            check_pngs(s, w, h, what)
            check(s["first"]["camera"]["p_world_cam"] == s["last"]["camera"]["p_world_cam"]
                  and s["first"]["camera"]["q_world_cam"] == s["last"]["camera"]["q_world_cam"],
                  "%s: the static camera moved" % what)
            start_dist = math.dist(s["first"]["robot"]["p_world_tcp"], s["p_world_goal"])
            check(start_dist > 0.05, "%s: the tcp starts only %.3f m from the goal: nothing to drive" % (what, start_dist))
            for obs in (s["first"], s["last"]):
                d = obs.get("depth")
                check(d is not None and (d["width"], d["height"]) == (w, h), "%s: depth image %s" % (what, d))
                check(d["valid_fraction"] > 0.5 and 0.2 < d["min_m"] < d["max_m"] < 5.0,
                      "%s: implausible depth range %s" % (what, d))
            # Bad actions: INVALID_ARGUMENT naming the field; nothing stepped; the next good Step works.
            bad = s["bad_actions"]
            check(bad is not None and len(bad["replies"]) == 2, "%s: bad-action probe missing: %s" % (what, bad))
            six, nan = bad["replies"]
            for reply, needles in ((six, ("action.values", "action[6]", "missing")),
                                   (nan, ("action.values", "action[2]", "not finite"))):
                check(reply["code"] == "INVALID_ARGUMENT", "%s: bad action %s gave %s" % (what, reply["action"], reply["code"]))
                for needle in needles:
                    check(needle in reply["details"], "%s: bad action %s: message %r lacks %r"
                          % (what, reply["action"], reply["details"], needle))
            check(bad["step_index_before"] == 1 and bad["step_index_after"] == 1,
                  "%s: bad actions moved step_index from %d to %d" % (what, bad["step_index_before"], bad["step_index_after"]))
            # (check_steps already showed the step after the probe reports step_index 2 at 0.2 s.)

            # 3. Determinism: the same seed gives the same first observation, another seed a different one.
            again, _ = run_client(args, server, ["--seed", "7", "--width", str(w), "--height", str(h), "--steps", "0"])
            other, _ = run_client(args, server, ["--seed", "8", "--steps", "0"])
            check_steps(again, 0, "seed 7 again")
            for key in ("objects", "robot"):
                check(again["first"][key] == s["first"][key], "seed 7 twice: first %s differ: %s vs %s"
                      % (key, s["first"][key], again["first"][key]))
            check(again["episode"] == s["episode"], "seed 7 twice: episode info differs")
            check(again["first"]["rgb"] == s["first"]["rgb"], "seed 7 twice: first frames differ: %s vs %s"
                  % (s["first"]["rgb"], again["first"]["rgb"]))
            check_episode_info(other, "seed 8")
            p7, p8 = s["first"]["objects"][0]["p_world_object"], other["first"]["objects"][0]["p_world_object"]
            check(math.dist(p7, p8) > 1e-3 or s["episode"]["object"] != other["episode"]["object"],
                  "seeds 7 and 8 give the same object pose %s" % p7)
            check(s["episode"]["p_world_place"] != other["episode"]["p_world_place"],
                  "seeds 7 and 8 give the same place anchor")

            # 4. Moving cameras: the camera pose changes from step to step, the intrinsics do not.
            for motion in ("orbit", "jitter"):
                m, _ = run_client(args, server, ["--seed", "7", "--camera", motion, "--steps", "5"])
                check_steps(m, 5, motion)
                check_image(m["first"], 224, 224, motion + " first frame")
                check_image(m["last"], 224, 224, motion + " last frame")
                moved = math.dist(m["first"]["camera"]["p_world_cam"], m["last"]["camera"]["p_world_cam"])
                turned = max(abs(a - b) for a, b in zip(m["first"]["camera"]["q_world_cam"], m["last"]["camera"]["q_world_cam"]))
                check(moved > 1e-4 or turned > 1e-4, "%s camera did not move in 5 steps" % motion)
                check(m["first"]["camera"]["intrinsics"] == m["last"]["camera"]["intrinsics"], "%s: intrinsics changed" % motion)

            # 5. A whole episode: it ends by itself at the 30 s time limit (the policy never grasps).
            # A mug: with the robot standing still, pots and thermoses currently jump off the table top
            # on their own in some episodes (e.g. seed 11 pot, seed 3 thermos), which the
            # object-stays-put check would flag; that is a simulator issue, not this client's.
            full, wall_s = run_client(args, server, ["--seed", "11", "--object", "mug", "--steps", "400"])
            what = "seed 11 full episode"
            check_episode_info(full, what)
            # The time limit is `time_s >= 30` on MuJoCo's accumulated d->time, which reads
            # 29.99999999999425 after 300 steps of 50 x 0.002 s: the episode then ends at step 301
            # (30.1 s), not 300. Either is accepted here; a note says which.
            check_steps(full, (EPISODE_STEPS, EPISODE_STEPS + 1), what)
            check_converged(full, what)
            ev = full["last"]["events"]
            check(ev["done"] and ev["timed_out"], "%s: last events %s, expected done and timed_out" % (what, ev))
            end_s = full["last"]["time_s"]
            check(abs(end_s - STEP_S * len(full["steps"])) < 1e-6 and end_s >= 30.0 - 1e-6,
                  "%s: ended at %.3f s after %d steps" % (what, end_s, len(full["steps"])))
            if len(full["steps"]) != EPISODE_STEPS:
                print("  note: the episode timed out at step %d (%.1f s), not %d (30.0 s)"
                      % (len(full["steps"]), end_s, EPISODE_STEPS), flush=True)
            check(not any(st["events"] for st in full["steps"][:-1]), "%s: events before the end: %s"
                  % (what, [st for st in full["steps"] if st["events"]][:3]))
            check_image(full["last"], 224, 224, what + " last frame")
            if wall_s > FULL_EPISODE_BUDGET_S:
                print("  note: the full episode took %.1f s (> %.0f s budget)" % (wall_s, FULL_EPISODE_BUDGET_S), flush=True)

            server.stop()
    except TestFailure as e:
        if server:
            server.kill()
            if server.log:
                print("--- sim_server output ---\n" + "\n".join(server.log[-50:]))
        print("FAIL: %s" % e, flush=True)
        return 1
    finally:
        if server:
            server.kill()
    print("PASS", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
