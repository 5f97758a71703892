#!/bin/bash
# The embedded demo on another seed: `bench/demo_seed.sh SEED [MODE] [SCAN_VOXEL_M]` simulates
# configs/simulate_demo.toml with `seed = SEED` into /tmp/rigcal-demo-SEED/rec, calibrates it with
# configs/demo.toml (MODE: joint as committed, or two-stage; optional LIO scan voxel) and prints
# the recording's size, the run time, the LIO's ATE against the truth (bench/lio_ate.py) and the
# error against the truth. Needs the release binary: `cargo build --release`.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bin=${RIGCAL:-${CARGO_TARGET_DIR:-$root/target}/release/rigcal}
seed=$1
mode=${2:-joint}
voxel=${3:-}
dir=/tmp/rigcal-demo-$seed
mkdir -p "$dir"
if [ ! -f "$dir/rec/recording.mcap" ]; then
    sed "s/^seed = .*/seed = $seed/" "$root/configs/simulate_demo.toml" > "$dir/sim.toml"
    "$bin" simulate "$dir/sim.toml" --out "$dir/rec" > "$dir/sim.log"
fi
extra=""
[ -n "$voxel" ] && extra=", scan_voxel_m = $voxel"
sed -e "s|../data/demo/garage|$dir/rec|g" -e "s|^mode = .*|mode = \"$mode\"|" \
    -e "s|accel_random_walk = 3.0e-3 }|accel_random_walk = 3.0e-3$extra }|" \
    "$root/configs/demo.toml" > "$dir/cal.toml"
rm -rf "$dir/out"
start=$(date +%s.%N)
"$bin" calibrate "$dir/cal.toml" --out "$dir/out" > "$dir/cal.log" 2>&1
end=$(date +%s.%N)
echo "seed $seed, $mode${voxel:+, scan_voxel_m $voxel}: recording $(stat -c %s "$dir/rec/recording.mcap") bytes, calibrate $(echo "$end - $start" | bc) s wall"
python3 "$root/bench/lio_ate.py" "$dir/out/lidar_lio.tum" "$dir/rec/truth_lidar.tum"
grep -A3 "against the truth" "$dir/cal.log" | tail -3
