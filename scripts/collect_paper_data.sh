#!/usr/bin/env bash
# Collects the Table I / Table II data of docs/reproduce.md: resumable (re-run the script to continue).
# Usage: scripts/collect_paper_data.sh OUT_DIR [MET_PER_MAP] [TEST_PER_SET]
set -euo pipefail
out=${1:-runs/paper}
met_n=${2:-12500}
test_n=${3:-1000}
jp=${JOULEPATH:-.venv/bin/joulepath}
dt=0.002   # validated against 1 ms within 1 % (docs/sim.md)
mkdir -p "$out/terrains"
gen() {  # family seed [terrain generate options...]
  local f="$out/terrains/$1-$2.npz"
  [ -f "$f" ] || "$jp" terrain generate --family "$1" --size 40 --resolution 0.0625 --seed "$2" "${@:3}" \
    --out "$f" >/dev/null
  echo "$f"
}
collect() {  # name family terrain-seed n sample-seed [terrain generate options...]
  local t; t=$(gen "$2" "$3" "${@:6}")
  local resume=()
  [ -d "$out/data/$1" ] && resume=(--resume)
  "$jp" collect --terrain "$t" -n "$4" --seed "$5" --out "$out/data/$1" --workers 2 --timestep "$dt" "${resume[@]}"
}
# Ramps for fitting the RampModel and the heuristic (training side), then MET training, then test sets on
# terrain seeds never used in training.
# Ramps: one plane each (about 21° and 18° of gradient); uniform headings give every pitch/roll on it.
collect ramps-fit ramps 300 "$test_n" 300 -p pitch=0.30 -p roll=0.22
collect met-a met 100 "$met_n" 100
collect ramps ramps 200 "$test_n" 200 -p pitch=-0.20 -p roll=0.25
collect utias utias 201 "$test_n" 201
collect seeker seeker 202 "$test_n" 202
collect quarry quarry 203 "$test_n" 203
collect gravelpit gravelpit 204 "$test_n" 204
collect met-b met 101 "$met_n" 101
