#!/usr/bin/env python3
"""A local stand-in for OpenVLA's REST server (openvla/openvla vla-scripts/deploy.py) that speaks exactly
its protocol, for tests/policy/openvla_rest_test.cpp. Standard library only (no numpy, no FastAPI).

POST /act, JSON body {"image": json_numpy, "instruction": str, "unnorm_key": str (optional)}, where
json_numpy is {"__numpy__": base64 of the C-order bytes, "dtype": "|u1", "shape": [H, W, 3]}.
The reply is HTTP 200 with a json_numpy "<f8" array of 7 numbers, or the JSON string "error" when the
request is malformed or names an unnorm_key the "model" does not know (deploy.py catches every
exception and answers "error"). Other paths: 404, as FastAPI answers.

The "model" is a deterministic function the test can check:
    [mean R / 255 * 0.01, mean G / 255 * 0.01, mean B / 255 * 0.01, 0.001 * len(instruction), 0, -0.002, 1]
Special instructions drive the failure paths: "sleep" never answers (until the process is killed),
"chunk" answers a [3, 7] "<f4" chunk, "badshape" a [6] array, "wild" dz = 0.9 m (outside the envelope).
Only 224 x 224 x 3 uint8 images are accepted (what OpenVLA's server is fed).
Prints "fake_openvla_server listening on port N" on stdout once it listens.
"""
import argparse
import base64
import json
import struct
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

KNOWN_UNNORM_KEYS = {"spacevla_anchors"}
NEVER = threading.Event()


def numpy_json(values, shape, dtype):
    fmt = "<%d%s" % (len(values), "d" if dtype == "<f8" else "f")
    return {"__numpy__": base64.b64encode(struct.pack(fmt, *values)).decode(), "dtype": dtype, "shape": shape}


def act(payload):
    """What deploy.py's predict_action does, with a trivial model; raises on anything malformed."""
    image, instruction = payload["image"], payload["instruction"]
    unnorm_key = payload.get("unnorm_key", None)
    assert isinstance(instruction, str)
    assert unnorm_key is None or unnorm_key in KNOWN_UNNORM_KEYS, "unknown unnorm_key %r" % unnorm_key
    assert image["dtype"] == "|u1" and image["shape"] == [224, 224, 3], "image %r %r" % (image["dtype"], image["shape"])
    data = base64.b64decode(image["__numpy__"], validate=True)
    assert len(data) == 224 * 224 * 3
    n = 224 * 224
    mean = [sum(data[c::3]) / n for c in range(3)]
    action = [mean[0] / 255 * 0.01, mean[1] / 255 * 0.01, mean[2] / 255 * 0.01, 0.001 * len(instruction), 0.0, -0.002, 1.0]
    if instruction == "sleep":
        NEVER.wait()
    if instruction == "chunk":
        return numpy_json(action + action + action, [3, 7], "<f4")
    if instruction == "badshape":
        return numpy_json(action[:6], [6], "<f8")
    if instruction == "wild":
        action[2] = 0.9
    return numpy_json(action, [7], "<f8")


class Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive, as uvicorn does

    def log_message(self, *args):
        pass

    def reply(self, status, value):
        body = json.dumps(value).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def do_POST(self):
        length = int(self.headers.get("Content-Length", "0"))
        body = self.rfile.read(length)
        if self.path != "/act":
            self.reply(404, {"detail": "Not Found"})
            return
        try:
            self.reply(200, act(json.loads(body)))
        except Exception:  # deploy.py: every failure answers the string "error"
            self.reply(200, "error")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--port", type=int, default=0)
    args = parser.parse_args()
    server = ThreadingHTTPServer(("127.0.0.1", args.port), Handler)
    server.daemon_threads = True
    print("fake_openvla_server listening on port %d" % server.server_address[1], flush=True)
    server.serve_forever()


if __name__ == "__main__":
    sys.exit(main())
