#!/usr/bin/env bash
# One command for the anchors policy from nothing: set up, build, collect the demonstrations, train
# tinyvla from scratch in what is left of a wall-clock budget (2 h by default: collect + train), then
# measure it in closed loop on fresh seeds. The recipe and its figures: assets/policies/README.md.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"

usage() {
  cat <<'EOF'
Usage: scripts/train_policy.sh [OPTIONS]

Collects two sets of DART demonstrations with a false close (static camera, seeds 8000.. and
8480.., place tolerance 1 cm), joins them (bench/union_datasets.py), trains tinyvla from scratch
(64-px fovea, gripper-change weight 4, seed 1) for the rest of the budget, and rolls the last
checkpoint out on fresh seeds (2000..). Everything goes under --out; an interrupted run resumes
(collect resumes byte for byte; a finished collect is not redone; training starts again).

Options:
  --out DIR             output folder (default: runs/policy)
  --hours H             wall-clock budget for collect + train, hours (default: 2)
  --episodes N          demonstrations per collect, two collects (default: 480)
  --train-min M         train for M minutes instead of what the budget leaves
  --eval-episodes N     closed-loop episodes of the result (default: 40; 0: none)
  --no-setup            skip scripts/setup.sh and scripts/build.sh (already built)
  -h, --help            this text

Environment: BUILD_DIR (default: <repo>/build).
Writes: DIR/data/{a,b,all}/ (datasets), DIR/train/ (best/, last/, training.json, loss_curve.png),
DIR/eval.json (per-episode closed-loop results), DIR/summary.json (times and figures).
EOF
}

out="runs/policy"; hours=2; episodes=480; train_min=""; eval_episodes=40; setup=1
while [[ $# -gt 0 ]]; do
  case "$1" in
    --out) out="$2"; shift 2 ;;
    --hours) hours="$2"; shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --train-min) train_min="$2"; shift 2 ;;
    --eval-episodes) eval_episodes="$2"; shift 2 ;;
    --no-setup) setup=0; shift ;;
    -h|--help) usage; exit 0 ;;
    *) echo "train_policy.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done
number='^[0-9]+([.][0-9]+)?$'
for pair in "hours:$hours" "episodes:$episodes" "eval-episodes:$eval_episodes" "train-min:${train_min:-0}"; do
  if ! [[ "${pair#*:}" =~ $number ]]; then
    echo "train_policy.sh: --${pair%%:*} must be a non-negative number, got '${pair#*:}'" >&2; exit 2
  fi
done
if ! [[ "$episodes" =~ ^[0-9]+$ ]] || (( episodes < 2 )); then
  echo "train_policy.sh: --episodes must be an integer of at least 2, got '$episodes'" >&2; exit 2
fi

if (( setup )); then
  "$root/scripts/setup.sh"
  "$root/scripts/build.sh"
fi
spacevla="${BUILD_DIR:-$root/build}/experiments/spacevla"
[[ -x "$spacevla" ]] || { echo "train_policy.sh: $spacevla not built (drop --no-setup)" >&2; exit 1; }

mkdir -p "$out/data"
t0=$(date +%s)
minutes_since() { awk -v a="$1" -v b="$(date +%s)" 'BEGIN { printf "%.1f", (b - a) / 60 }'; }
step() { echo; echo "== $(date +%H:%M:%S) [$(minutes_since "$t0") min] $*"; }

# The collect both sets share: DART noise on the executed motion (the labels stay the expert's), a
# false close in half the episodes, the 1 cm place tolerance (assets/policies/README.md: why each).
collect() {
  "$spacevla" collect --out "$1" --episodes "$episodes" --seed "$2" --camera static \
    --train-fraction 0.9 --dart-sigma-m 0.003 --dart-sigma-rad 0.02 --place-tolerance 0.01 \
    --dart-false-close 0.5
}
step "collect $episodes demonstrations, seeds 8000.. -> $out/data/a"
collect "$out/data/a" 8000
step "collect $episodes demonstrations, seeds 8480.. -> $out/data/b"
collect "$out/data/b" 8480
step "join them -> $out/data/all"
rm -rf "$out/data/all"
python3 "$root/bench/union_datasets.py" --out "$out/data/all" "$out/data/a" "$out/data/b"
collect_min=$(minutes_since "$t0")

if [[ -z "$train_min" ]]; then
  # What the budget leaves, less 3 min for loading the frames and the last validation, which the
  # trainer's clock does not count.
  train_min=$(awk -v h="$hours" -v c="$collect_min" 'BEGIN { m = h * 60 - c - 3; printf "%.1f", m }')
  if awk -v m="$train_min" 'BEGIN { exit !(m < 10) }'; then
    echo "train_policy.sh: collect took $collect_min min of the ${hours} h budget; training gets 10 min" \
         "instead of $train_min (the result will be weaker; --train-min or --hours to choose)" >&2
    train_min=10
  fi
fi
step "train tinyvla from scratch for $train_min min -> $out/train"
rm -rf "$out/train"
"$spacevla" train --data "$out/data/all" --out "$out/train" --fovea 64 --gripper-change-weight 4 \
  --epochs 60 --budget-min "$train_min" --seed 1
total_min=$(minutes_since "$t0")

if (( eval_episodes > 0 )); then
  step "closed loop: $eval_episodes fresh episodes (seeds 2000..) -> $out/eval.json"
  "$spacevla" rollout --checkpoint "$out/train/last" --episodes "$eval_episodes" --seed 2000 \
    --workers 2 --json "$out/eval.json"
fi

python3 - "$out" "$collect_min" "$total_min" "$train_min" "$hours" <<'EOF'
import json, os, sys
out, collect_min, total_min, train_min, hours = sys.argv[1:]
summary = {"collect_min": float(collect_min), "collect_and_train_min": float(total_min),
           "train_budget_min": float(train_min), "budget_h": float(hours),
           "checkpoint": os.path.join(out, "train", "last")}
with open(os.path.join(out, "data", "all", "dataset.json")) as f:
    dataset = json.load(f)
summary["train_episodes"] = dataset["train_episodes"]
summary["val_episodes"] = dataset["val_episodes"]
with open(os.path.join(out, "train", "training.json")) as f:
    training = json.load(f)
summary["train_frames"] = training["train_frames"]
summary["epochs"] = len(training["epochs"])
if training["epochs"]:
    last = training["epochs"][-1]
    summary["val_event_error_cm"] = {"grasp": last["grasp_error_cm"], "place": last["place_error_cm"]}
eval_path = os.path.join(out, "eval.json")
if os.path.exists(eval_path):
    with open(eval_path) as f:
        ev = json.load(f)
    n = len(ev["episodes"])
    summary["closed_loop"] = {"episodes": n, "full_task": ev["full_success"], "grasp": ev["grasp_success"]}
with open(os.path.join(out, "summary.json"), "w") as f:
    json.dump(summary, f, indent=2)
print(json.dumps(summary, indent=2))
EOF
