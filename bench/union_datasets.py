#!/usr/bin/env python3
"""Union of `spacevla collect` datasets for training on more demonstrations than one collect wrote.

    bench/union_datasets.py --out data/union A B [C ...]

Writes --out with a symbolic link per episode folder of every input (each keeps its split: a val episode
stays a val episode), a dataset.json manifest listing them all, and dataset_statistics.json recomputed
over the union's training split the way collect computes it (mean, population std, min, max and the
linearly interpolated q01 / q99 of every recorded action and of the state it was taken from). It is what
`spacevla train --data` reads; nothing else of collect's layout (previews, per-affordance figures) is
rewritten. The inputs must share one statistics key (all with anchors or all without), agree on the
collect settings in `must_agree` below (the first input's config is kept, less its seed and episode count:
each episode keeps its seed) and must not share an episode folder name.

Used by the data-size study in assets/policies/README.md (the 901-episode point). Python stdlib only.
"""
import argparse
import json
import math
import os
import sys


def quantile_sorted(values, p):
    position = p * (len(values) - 1)
    below = int(math.floor(position))
    above = min(below + 1, len(values) - 1)
    w = position - below
    return values[below] + w * (values[above] - values[below])


def column_statistics(rows):
    n = len(rows)
    out = {k: [] for k in ("mean", "std", "min", "max", "q01", "q99")}
    for k in range(len(rows[0])):
        column = [r[k] for r in rows]
        mean = sum(column) / n
        out["mean"].append(mean)
        out["std"].append(math.sqrt(sum((v - mean) ** 2 for v in column) / n))
        column.sort()
        out["min"].append(column[0])
        out["max"].append(column[-1])
        out["q01"].append(quantile_sorted(column, 0.01))
        out["q99"].append(quantile_sorted(column, 0.99))
    return out


def proprio_row(step):
    """[x y z roll pitch yaw gripper_opening]: collect's proprio convention (R = Rz Ry Rx, roll in [0, 2 pi))."""
    w, x, y, z = step["T_world_tcp"]["q_wxyz"]
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    r20 = 2 * (x * z - w * y)
    r10 = 2 * (x * y + w * z)
    r00 = 1 - 2 * (y * y + z * z)
    roll = math.atan2(r21, r22)
    if roll < 0:
        roll += 2 * math.pi
    pitch = math.asin(max(-1.0, min(1.0, -r20)))
    yaw = math.atan2(r10, r00)
    return list(step["T_world_tcp"]["p"]) + [roll, pitch, yaw, step["gripper_opening"]]


def read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        sys.exit(f"union_datasets: {path}: {e}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="new dataset folder (must not exist)")
    parser.add_argument("inputs", nargs="+", help="datasets written by spacevla collect")
    args = parser.parse_args()
    if os.path.exists(args.out):
        sys.exit(f"union_datasets: {args.out} exists; give a new folder")

    # collect's settings that the training's closed loop and DAgger read from the manifest (anchors,
    # the labeller's step and place tolerance, the step limit) or that one network cannot mix (the
    # camera, the frame size, the mask mode): the inputs must agree on them.
    must_agree = ("anchors", "camera", "width", "height", "mask_mode", "max_steps", "expert_step_m",
                  "place_tolerance_m", "dataset_name")
    name, key, config, episodes, seen = None, None, None, [], set()
    action_rows, proprio_rows, trajectories = [], [], 0
    for root in args.inputs:
        manifest = read_json(os.path.join(root, "dataset.json"))
        stats = read_json(os.path.join(root, "dataset_statistics.json"))
        if name is None:
            name, key, config = manifest["name"], next(iter(stats)), manifest.get("config", {})
            template_mask = stats[key]["action"]["mask"]
        elif manifest["name"] != name:
            sys.exit(f"union_datasets: {root} is '{manifest['name']}', the first input '{name}'")
        else:
            for k in must_agree:
                if manifest.get("config", {}).get(k) != config.get(k):
                    sys.exit(f"union_datasets: {root}: config.{k} is {manifest.get('config', {}).get(k)!r}, "
                             f"the first input's {config.get(k)!r}")
        for e in manifest["episodes"]:
            if e["directory"] in seen:
                sys.exit(f"union_datasets: {root}: episode folder {e['directory']} is in two inputs")
            seen.add(e["directory"])
            episode = dict(e, source=os.path.abspath(root))
            episodes.append(episode)
            if e["split"] != "train":
                continue
            trajectories += 1
            folder = os.path.join(root, e["directory"])
            with open(os.path.join(folder, "openvla_train.jsonl")) as f:
                actions = [json.loads(line)["action"] for line in f if line.strip()]
            with open(os.path.join(folder, "trajectory.jsonl")) as f:
                steps = [json.loads(line) for line in f if line.strip()]
            if len(steps) < len(actions):
                sys.exit(f"union_datasets: {folder}: fewer trajectory rows than actions")
            action_rows += actions
            proprio_rows += [proprio_row(s) for s in steps[: len(actions)]]
        print(f"{root}: {len(manifest['episodes'])} episodes", file=sys.stderr)

    os.makedirs(args.out)
    for e in episodes:
        os.symlink(os.path.join(e["source"], e["directory"]), os.path.join(args.out, e["directory"]))
    statistics = {key: {"action": dict(column_statistics(action_rows), mask=template_mask),
                        "proprio": column_statistics(proprio_rows),
                        "num_transitions": len(action_rows), "num_trajectories": trajectories}}
    with open(os.path.join(args.out, "dataset_statistics.json"), "w") as f:
        json.dump(statistics, f, indent=2)
    manifest = {"name": name, "union_of": [os.path.abspath(r) for r in args.inputs],
                "config": {k: v for k, v in config.items() if k not in ("seed", "episodes")}, "episodes": episodes,
                "train_episodes": trajectories, "val_episodes": sum(e["split"] == "val" for e in episodes),
                "excluded_episodes": sum(e["split"] == "excluded" for e in episodes)}
    with open(os.path.join(args.out, "dataset.json"), "w") as f:
        json.dump(manifest, f, indent=2)
    print(f"{args.out}: {len(episodes)} episodes ({trajectories} train), {len(action_rows)} train transitions",
          file=sys.stderr)


if __name__ == "__main__":
    main()
