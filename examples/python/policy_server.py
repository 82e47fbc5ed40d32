#!/usr/bin/env python3
"""An example spacevla.v1.PolicyService in Python: copy this file and put your own model in `Model`.

SpaceVLA's C++ side reaches it through the `grpc` backend, in-process in the episode runner
(spacevla::policy::RemotePolicy) or behind `policy_server --backend grpc --target HOST:PORT`, which adds
the health service, dataset-statistics checks and its own limits in front of it.

What a request carries (protos/spacevla/v1/policy.proto, conventions in common.proto):
  image        the anchor-marked RGB frame; the C++ clients send RAW_RGB8 (width * height * 3 bytes,
               row-major, top-left origin, R G B); this example refuses PNG (decode it with Pillow in
               your copy if your clients send PNG)
  depth        optional RAW_DEPTH32F (float32 metres along the optical axis; 0 unknown)
  robot        optional RobotState: T_world_tcp (pose, quaternion fields qw qx qy qz) and
               gripper_opening [0 closed, 1 open]
  instruction  the task in words; stage PRE_GRASP / POST_GRASP; unnorm_key (dataset statistics key)
What it answers: Action(values=[dx, dy, dz, droll, dpitch, dyaw, gripper]), translation in metres in
the world frame, rotation deltas in radians (extrinsic roll-pitch-yaw about the world axes), gripper
0 closed / 1 open; |d| <= 0.5 m, |rotation| <= pi, gripper in [0, 1]. Optionally a chunk of future
actions starting with `action`; inference_ms, the model's time.

The example model is a stand-in that needs no numpy: while a green grasp mark is in view it servoes the
TCP toward --goal (world frame, metres) by at most --max-step-m per component per step, gripper open;
with no mark in view it holds still. Replace Model.predict with your network.

Malformed requests get INVALID_ARGUMENT naming the field; a request without robot state gets
FAILED_PRECONDITION (this model needs the TCP position). Prints "policy_server.py listening on port N".
Needs Debian's python3-grpcio and python3-protobuf (run it with /usr/bin/python3) and the stubs the
build generates into build/python (--stubs, else $SPACEVLA_PY_STUBS, else ../../build/python).
"""
import argparse
import os
import sys
import time
from concurrent import futures


class Model:
    """Replace this class with your policy. predict() gets plain Python values and returns 7 floats
    (or a list of 7-float lists: a chunk, the first one executed now)."""

    def __init__(self, goal_world, max_step_m):
        self.goal_world = goal_world
        self.max_step_m = max_step_m

    @staticmethod
    def green_mark_pixels(rgb, width, height):
        """Pixels where green dominates by 64 levels: the grasp mark alpha-composited into the frame."""
        r, g, b = rgb[0::3], rgb[1::3], rgb[2::3]
        return sum(1 for i in range(width * height) if g[i] >= r[i] + 64 and g[i] >= b[i] + 64)

    def predict(self, rgb, width, height, instruction, p_world_tcp, gripper_opening, stage, unnorm_key):
        if self.green_mark_pixels(rgb, width, height) == 0:
            return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        step = [max(-self.max_step_m, min(self.max_step_m, g - p)) for g, p in zip(self.goal_world, p_world_tcp)]
        return step + [0.0, 0.0, 0.0, 1.0]


def import_modules(stubs_dir):
    stubs_dir = stubs_dir or os.environ.get("SPACEVLA_PY_STUBS") or os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "..", "..", "build", "python")
    sys.path.insert(0, stubs_dir)
    try:
        import grpc
        from spacevla.v1 import common_pb2, policy_pb2, policy_pb2_grpc
    except ImportError as e:
        sys.exit("policy_server.py: cannot import grpc or the stubs from %s (%s); build the target "
                 "spacevla_python_stubs and run with /usr/bin/python3" % (stubs_dir, e))
    return grpc, common_pb2, policy_pb2, policy_pb2_grpc


def make_servicer(grpc, common_pb2, policy_pb2, policy_pb2_grpc, model):
    class PolicyService(policy_pb2_grpc.PolicyServiceServicer):
        def Predict(self, request, context):
            image = request.image
            if not request.HasField("image"):
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, "image: missing")
            if image.encoding != common_pb2.Image.RAW_RGB8:
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, "image.encoding: this example reads RAW_RGB8 only")
            if image.width == 0 or image.height == 0 or len(image.data) != image.width * image.height * 3:
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, "image.data: %d bytes, expected %d x %d x 3 = %d for RAW_RGB8"
                              % (len(image.data), image.width, image.height, image.width * image.height * 3))
            if not request.instruction.strip():
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, "instruction: empty")
            if not request.HasField("robot"):
                context.abort(grpc.StatusCode.FAILED_PRECONDITION, "robot: this model needs the robot state (T_world_tcp)")
            t = request.robot.T_world_tcp.translation
            start = time.perf_counter()
            out = model.predict(image.data, image.width, image.height, request.instruction, [t.x, t.y, t.z],
                                request.robot.gripper_opening, request.stage, request.unnorm_key)
            inference_ms = (time.perf_counter() - start) * 1000.0
            chunk = out if out and isinstance(out[0], (list, tuple)) else [out]
            reply = policy_pb2.PredictResponse(action=common_pb2.Action(values=chunk[0]), inference_ms=inference_ms)
            if len(chunk) > 1:
                reply.chunk.extend(common_pb2.Action(values=a) for a in chunk)
            return reply

    return PolicyService()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--listen", default="127.0.0.1:50060", help="host:port (port 0 picks a free one)")
    parser.add_argument("--stubs", help="folder holding the generated spacevla/v1/*_pb2.py")
    parser.add_argument("--goal", default="0.3,0.0,0.2", help="example model: goal of the TCP, world x,y,z in metres")
    parser.add_argument("--max-step-m", type=float, default=0.05, help="example model: largest step per component")
    parser.add_argument("--max-message-mb", type=int, default=64, help="largest request or reply, MiB")
    args = parser.parse_args(argv)
    grpc, common_pb2, policy_pb2, policy_pb2_grpc = import_modules(args.stubs)
    goal = [float(v) for v in args.goal.split(",")]
    if len(goal) != 3:
        parser.error("--goal needs x,y,z")
    limit = args.max_message_mb << 20
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4),
                         options=[("grpc.max_receive_message_length", limit), ("grpc.max_send_message_length", limit)])
    policy_pb2_grpc.add_PolicyServiceServicer_to_server(
        make_servicer(grpc, common_pb2, policy_pb2, policy_pb2_grpc, Model(goal, args.max_step_m)), server)
    port = server.add_insecure_port(args.listen)
    if port == 0:
        sys.exit("policy_server.py: cannot listen on %s" % args.listen)
    server.start()
    print("policy_server.py listening on port %d" % port, flush=True)
    try:
        server.wait_for_termination()
    except KeyboardInterrupt:
        server.stop(grace=2)


if __name__ == "__main__":
    main()
