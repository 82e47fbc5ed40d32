#!/usr/bin/env bash
# One command for the anchors policy from nothing: set up, build, collect the demonstrations, train
# tinyvla from scratch for 50 min and 20 more (less if collect + train would not fit in --hours, 2 by
# default), then measure it in closed loop on fresh seeds. With the defaults it is the command that made the
# shipped assets/policies/tinyvla_anchors (that README: figures and times) with the expert of commit
# 5cd343f; since then the expert pitches side handles 40 deg below horizontal, so its collects differ.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"

usage() {
  cat <<'EOF'
Usage: scripts/train_policy.sh [OPTIONS]

Collects two sets of DART demonstrations with a false close (static camera, seeds 8000.. and
8000+N.., place tolerance 1 cm), joins them (bench/union_datasets.py), trains tinyvla from scratch
(64-px fovea, gripper-change weight 4, seed 1) for 50 min, then 20 min more from its last
checkpoint (seed 2), and rolls the final checkpoint out on fresh seeds (2000..). With the defaults
this is how the shipped anchors policy was made (with the expert of commit 5cd343f: side handles
horizontal; they are pitched 40 deg since, so the collects now differ): about 1.9 h for collect +
train on the 2-core machine it was measured on. Everything goes under --out;
an interrupted run resumes (collect resumes byte for byte, a finished one is not redone; training
starts again).

Options:
  --out DIR             output folder (default: out/policy)
  --hours H             wall-clock limit for collect + train, hours (default: 2): training is
                        shortened to fit (at least 10 min) when collect was slow
  --episodes N          demonstrations per collect, two collects (default: 480)
  --train-min M         the from-scratch training's wall-clock budget, minutes (default: 50)
  --more-min M          then a second call from its last checkpoint, minutes (default: 20; 0: none)
  --eval-episodes N     closed-loop episodes of the result (default: 40; 0: none)
  --no-setup            skip scripts/setup.sh and scripts/build.sh (already built)
  -h, --help            this text

Environment: BUILD_DIR (default: <repo>/build).
Writes: DIR/data/{a,b,all}/ (datasets), DIR/train/ and DIR/train_more/ (best/, last/, training.json,
loss_curve.png; the policy: DIR/train_more/last),
DIR/eval.json (per-episode closed-loop results), DIR/summary.json (times and figures).
EOF
}

out="out/policy"; hours=2; episodes=480; train_min=50; more_min=20; eval_episodes=40; setup=1
while [[ $# -gt 0 ]]; do
  case "$1" in
    --out) out="$2"; shift 2 ;;
    --hours) hours="$2"; shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --train-min) train_min="$2"; shift 2 ;;
    --more-min) more_min="$2"; shift 2 ;;
    --eval-episodes) eval_episodes="$2"; shift 2 ;;
    --no-setup) setup=0; shift ;;
    -h|--help) usage; exit 0 ;;
    *) echo "train_policy.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done
number='^[0-9]+([.][0-9]+)?$'
for pair in "hours:$hours" "episodes:$episodes" "eval-episodes:$eval_episodes" "train-min:$train_min" "more-min:$more_min"; do
  if ! [[ "${pair#*:}" =~ $number ]]; then
    echo "train_policy.sh: --${pair%%:*} must be a non-negative number, got '${pair#*:}'" >&2; exit 2
  fi
done
if awk -v m="$train_min" 'BEGIN { exit !(m <= 0) }'; then
  echo "train_policy.sh: --train-min must be more than 0 minutes, got '$train_min'" >&2; exit 2
fi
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
# The second set's seeds follow the first's (8480.. with the default 480), so no episode is drawn twice.
seed_b=$((8000 + episodes))
step "collect $episodes demonstrations, seeds 8000.. -> $out/data/a"
collect "$out/data/a" 8000
step "collect $episodes demonstrations, seeds $seed_b.. -> $out/data/b"
collect "$out/data/b" "$seed_b"
step "join them -> $out/data/all"
rm -rf "$out/data/all"
python3 "$root/bench/union_datasets.py" --out "$out/data/all" "$out/data/a" "$out/data/b"
collect_min=$(minutes_since "$t0")

# What --hours leaves, less 3 min for loading the frames and the last validations (the trainer's
# clock does not count them). The second call gives way first.
left_min=$(awk -v h="$hours" -v c="$collect_min" 'BEGIN { printf "%.1f", h * 60 - c - 3 }')
fit=$(awk -v t="$train_min" -v m="$more_min" -v l="$left_min" 'BEGIN {
  if (t + m <= l) { printf "%s %s", t, m; exit }
  if (t <= l) { r = l - t; printf "%s %.1f", t, (r < 2 ? 0 : r); exit }
  printf "%.1f 0", (l < 10 ? 10 : l) }')
if [[ "$fit" != "$train_min $more_min" ]]; then
  echo "train_policy.sh: collect took $collect_min min; to end within ${hours} h training gets" \
       "${fit% *} + ${fit#* } min instead of $train_min + $more_min (the result will be weaker than the shipped" \
       "one; --hours to allow more)" >&2
  train_min=${fit% *}; more_min=${fit#* }
fi
# The network and loss of both calls (the second must match the first to start from its weights).
recipe=(--data "$out/data/all" --fovea 64 --gripper-change-weight 4 --epochs 60)
step "train tinyvla from scratch for $train_min min -> $out/train"
rm -rf "$out/train" "$out/train_more"
"$spacevla" train "${recipe[@]}" --out "$out/train" --budget-min "$train_min" --seed 1
checkpoint="$out/train/last"
if awk -v m="$more_min" 'BEGIN { exit !(m > 0) }'; then
  # A second call from where the first ended, its learning rate decayed anew: measured, 20 more
  # minutes took the 50-minute model from 45 to 55 / 80 fresh episodes (assets/policies/README.md).
  step "train $more_min min more from $checkpoint -> $out/train_more"
  "$spacevla" train "${recipe[@]}" --out "$out/train_more" --init "$checkpoint" --budget-min "$more_min" --seed 2
  checkpoint="$out/train_more/last"
fi
total_min=$(minutes_since "$t0")

if (( eval_episodes > 0 )); then
  step "closed loop: $eval_episodes fresh episodes (seeds 2000..) -> $out/eval.json"
  "$spacevla" rollout --checkpoint "$checkpoint" --episodes "$eval_episodes" --seed 2000 \
    --workers 2 --json "$out/eval.json"
fi

python3 - "$out" "$collect_min" "$total_min" "$train_min" "$more_min" "$hours" "$checkpoint" <<'EOF'
import json, os, sys
out, collect_min, total_min, train_min, more_min, hours, checkpoint = sys.argv[1:]
summary = {"collect_min": float(collect_min), "collect_and_train_min": float(total_min),
           "train_budget_min": float(train_min), "more_budget_min": float(more_min),
           "budget_h": float(hours), "checkpoint": checkpoint}
with open(os.path.join(out, "data", "all", "dataset.json")) as f:
    dataset = json.load(f)
summary["train_episodes"] = dataset["train_episodes"]
summary["val_episodes"] = dataset["val_episodes"]
with open(os.path.join(out, "train", "training.json")) as f:
    training = json.load(f)
summary["train_frames"] = training["train_frames"]
summary["epochs"] = len(training["epochs"])
more_path = os.path.join(out, "train_more", "training.json")
if float(more_min) > 0 and os.path.exists(more_path):
    with open(more_path) as f:
        training = json.load(f)  # the final checkpoint's record
    summary["more_epochs"] = len(training["epochs"])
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
