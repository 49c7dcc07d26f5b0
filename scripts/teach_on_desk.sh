#!/usr/bin/env bash
# Teach the shipped model a road on the desk, as a field user would (docs/teach_your_road.md):
# demonstrations by an erring pilot, a dataset from their logs, a fine-tune, then the
# fine-tuned weights fly the road; every number of experiments/2026-12-25-teach-a-road.md.
#
#   scripts/teach_on_desk.sh ROUTE.json OUT [SEEDS]
#
# The pilot: the geometric pilot (a perfect perceiver) with a steering bias and noise
# correlated over a few metres, so the drone weaves across the road and back (the data
# holds recoveries), as a person flying by eye would. Three flights, biased left, right
# and not at all. Virtual time, 0.1 s forced latency (a3d hil run --clock virtual).
set -euo pipefail
ROUTE=$1
OUT=$2
SEEDS=${3:-10}
PY=${PY:-python}
A3D="$PY -m a3d.cli"
mkdir -p "$OUT/demo"
stamp() { date -u +%H:%M:%S; }

echo "$(stamp) demonstrations"
i=0
for pilot in "label:1,bias=0.04,noise=0.12,corr=6" "label:1,bias=-0.04,noise=0.12,corr=6" \
    "label:1,noise=0.15,corr=10"; do
    i=$((i + 1))
    [ -f "$OUT/demo/demo-$i.mcap" ] || $A3D hil run --clock virtual --route "$ROUTE" \
        --forced-latency-s 0.1 --pilot "$pilot" --seed $((10 + i)) --log-frames png \
        --log "$OUT/demo/demo-$i.mcap" > "$OUT/demo/demo-$i.txt"
    tail -4 "$OUT/demo/demo-$i.txt"
done

echo "$(stamp) dataset"
[ -f "$OUT/ds/manifest.json" ] || $A3D model dataset --route "$ROUTE" --out "$OUT/ds" \
    --from-log "$OUT/demo/demo-1.mcap" --from-log "$OUT/demo/demo-2.mcap" \
    --from-log "$OUT/demo/demo-3.mcap" > "$OUT/ds.txt"
cat "$OUT/ds.txt"

echo "$(stamp) fine-tune (the teach preset: 10 x 100 steps, replay 0.1)"
resume=""
[ -f "$OUT/taught/checkpoint.pt" ] && resume=--resume  # a killed fine-tune goes on
[ -f "$OUT/taught/manifest.json" ] || $A3D model train --from-weights a3d/nav/weights \
    --data "$OUT/ds" --out "$OUT/taught" --quiet $resume > "$OUT/train.txt"
tail -3 "$OUT/train.txt"

echo "$(stamp) flights of the shipped weights on the road (before), then the fine-tuned ones"
$A3D study latency --route "$ROUTE" --latency-s 0.1 --seeds "$SEEDS" --out "$OUT/before" \
    --workers 1 --quiet | tail -3
$A3D study latency --route "$ROUTE" --latency-s 0.1 --seeds "$SEEDS" --weights "$OUT/taught" \
    --out "$OUT/after" --workers 1 --quiet | tail -3

echo "$(stamp) open loop: the demonstrations' held-out frames, then the route's rendered frames"
for w in shipped taught; do
    wdir=a3d/nav/weights
    [ $w = taught ] && wdir="$OUT/taught"
    [ -f "$OUT/eval-demo-val-$w.json" ] || $A3D model eval --data "$OUT"/ds/val/*.npz \
        --weights "$wdir" --json --quiet > "$OUT/eval-demo-val-$w.json"
done
for w in shipped taught; do
    wdir=a3d/nav/weights
    [ $w = taught ] && wdir="$OUT/taught"
    [ -f "$OUT/eval-route-$w.json" ] || $A3D model eval --route "$ROUTE" --frames 600 \
        --weights "$wdir" --json --quiet > "$OUT/eval-route-$w.json"
done

echo "$(stamp) flights on campus and coastline (forgetting)"
$A3D study latency --route campus --route coastline --latency-s 0.1 --seeds "$SEEDS" \
    --weights "$OUT/taught" --out "$OUT/after-shipped-routes" --workers 1 --quiet | tail -4
echo "$(stamp) done"
