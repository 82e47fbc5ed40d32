#!/usr/bin/python3
"""Runs examples/python/anchor_client.py against live anchor_server processes and checks its output.

Registered as the ctest `python_example_client` (tests/python/CMakeLists.txt). Any failed check makes
it exit non-zero. Run by hand:

  SPACEVLA_PY_STUBS=build/python /usr/bin/python3 tests/python/run_client_test.py \
      --server-bin build/anchor_server/anchor_server \
      --client examples/python/anchor_client.py --assets assets
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import server_process
from server_process import TestFailure, check

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
CLIENT_TIMEOUT_S = 60


def Server(binary, db, assets, token=None):
    """An anchor_server child process on 127.0.0.1 with a free port."""
    cmd = [binary, "--listen", "127.0.0.1:0", "--db", db, "--assets", assets]
    if token:
        cmd += ["--token", token]
    env = dict(os.environ)
    env.pop("SPACEVLA_TOKEN", None)  # the server reads its token default from there
    return server_process.Server("anchor_server", cmd, env)


def run_client(args, client_args):
    cmd = [sys.executable, args.client] + client_args
    print("$ " + " ".join(cmd), flush=True)
    try:
        r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=CLIENT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise TestFailure("anchor_client.py did not finish within %d s" % CLIENT_TIMEOUT_S) from None
    sys.stdout.write(r.stdout)
    sys.stdout.write(r.stderr)
    sys.stdout.flush()
    return r


def parse_records(stdout):
    records = []
    for i, line in enumerate(stdout.splitlines()):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as e:
            raise TestFailure("client stdout line %d is not JSON (%s): %r" % (i + 1, e, line)) from None
    return records


def check_success(r, out_dir, scene):
    check(r.returncode == 0, "anchor_client.py exited with %d" % r.returncode)
    records = parse_records(r.stdout)
    masks = [x for x in records if x.get("record") == "mask"]
    anchors = [x for x in records if x.get("record") == "anchor"]
    check(len(masks) == 2, "expected 2 mask lines, got %d" % len(masks))
    check(len(anchors) == 2, "expected 2 listed anchors, got %d" % len(anchors))
    by_kind = {m["kind"]: m for m in masks}
    check(sorted(by_kind) == ["GRASP", "PLACE"], "mask kinds are %s" % sorted(by_kind))
    for m in masks:
        for key in ("anchor_id", "kind", "pixel_count", "bbox", "visible_fraction", "occluded"):
            check(key in m, "mask line lacks %r: %s" % (key, m))
    check(by_kind["GRASP"]["pixel_count"] > 20, "grasp pixel_count %d <= 20" % by_kind["GRASP"]["pixel_count"])
    check(by_kind["PLACE"]["pixel_count"] > 20, "place pixel_count %d <= 20" % by_kind["PLACE"]["pixel_count"])
    check({m["anchor_id"] for m in masks} == {a["anchor_id"] for a in anchors},
          "masked and listed anchor ids differ")
    parents = {a["kind"]: a["parent_object_id"] for a in anchors}
    check(parents == {"GRASP": "mug", "PLACE": "table"}, "anchor parents are %s" % parents)
    png = os.path.join(out_dir, "%s_composited.png" % scene)
    check(os.path.isfile(png), "no PNG at %s" % png)
    with open(png, "rb") as f:
        data = f.read()
    check(data.startswith(PNG_MAGIC), "%s does not start with the PNG signature" % png)
    # IHDR right after the signature: width and height big-endian at bytes 16..24.
    check(data[12:16] == b"IHDR", "%s: first chunk is not IHDR" % png)
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    check((width, height) == (224, 224), "%s is %dx%d, expected 224x224" % (png, width, height))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--server-bin", required=True, help="path of the anchor_server binary")
    p.add_argument("--client", required=True, help="path of examples/python/anchor_client.py")
    p.add_argument("--assets", required=True, help="asset folder for the server (holds meshes/)")
    args = p.parse_args()
    check(os.environ.get("SPACEVLA_PY_STUBS"), "set SPACEVLA_PY_STUBS to the generated stubs folder")

    servers = []
    try:
        with tempfile.TemporaryDirectory(prefix="spacevla_pytest_") as tmp:
            # 1. Open server: the full demo, twice (the second run finds the scene and recreates it).
            open_server = Server(args.server_bin, os.path.join(tmp, "open.db"), args.assets)
            servers.append(open_server)
            for attempt in (1, 2):
                out_dir = os.path.join(tmp, "out%d" % attempt)
                r = run_client(args, ["--server", open_server.address, "--out", out_dir])
                check_success(r, out_dir, "py_demo")
                if attempt == 2:
                    check("already exists" in r.stderr, "second run did not report recreating the scene")
            open_server.stop()

            # 2. Token server: a wrong token and no token are refused, the right one works.
            token_server = Server(args.server_bin, os.path.join(tmp, "token.db"), args.assets, token="s3cret")
            servers.append(token_server)
            for client_token in (["--token", "wrong"], []):
                r = run_client(args, ["--server", token_server.address] + client_token)
                check(r.returncode != 0, "client with %s exited 0 against a --token server" % (client_token or "no token"))
                check("UNAUTHENTICATED" in r.stdout + r.stderr,
                      "client with %s did not report UNAUTHENTICATED" % (client_token or "no token"))
            out_dir = os.path.join(tmp, "out_token")
            r = run_client(args, ["--server", token_server.address, "--token", "s3cret", "--out", out_dir])
            check_success(r, out_dir, "py_demo")
            token_server.stop()
    except TestFailure as e:
        for s in servers:
            s.kill()
            if s.log:
                print("--- anchor_server output ---\n" + "\n".join(s.log))
        print("FAIL: %s" % e, flush=True)
        return 1
    finally:
        for s in servers:
            s.kill()
    print("PASS", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
