#!/usr/bin/env bash
# Replicates the paper's Table 3.1 on real data: d_15 from one hippocampus to
# other subcortical structures and TOSCA shapes, by exhaustive search
# (2^15 = 32,768 sign vectors) and by FBS with n0 = 3 and n0 = 4; prints a
# Markdown table with distances, times and the FBS error
# (exhaustive - FBS) / exhaustive (<= 0: FBS is an upper bound).
#
# usage: [TARGETS="subcortical/x.off ..."] bench/table31/run.sh [BUILD_DIR]   (default: build)
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
. "$here/bench/lib.sh"
bench_help "$0" "$@"
build=${1:-$here/build}
specl2=$build/clients/specl2
bench_need "$specl2"
data=${SL2_DATA_DIR:-$here/../shared/data}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
K=15

ref=$data/subcortical/enigma_lh_hippocampus.off
targets=(
  subcortical/enigma_rh_hippocampus.off
  subcortical/shanapy_hippocampus.off
  subcortical/enigma_lh_amygdala.off
  subcortical/enigma_lh_thalamus.off
  subcortical/enigma_lh_putamen.off
  subcortical/enigma_lh_pallidum.off
  # enigma_lh_caudate.off is left out: its face 17 repeats a vertex position (zero area)
  tosca_r5k/cat0.off
  tosca_r5k/dog0.off
  tosca_r5k/horse0.off
  tosca_r5k/david0.off
)

spec() { # mesh -> spectrum file (largest component kept: enigma caudate has two)
  local out=$work/$(basename "$1" .off).sl2
  [ -f "$out" ] || "$specl2" eigen "$1" -k $K -o "$out" --largest-component >/dev/null
  echo "$out"
}
if [ -n "${TARGETS:-}" ]; then read -r -a targets <<<"$TARGETS"; fi
r=$(spec "$ref")
echo "| target | vertices | exhaustive d_15 | time (s) | FBS n0=3 | time (s) | error | FBS n0=4 | time (s) | error |"
echo "|---|---|---|---|---|---|---|---|---|---|"
for t in "${targets[@]}"; do
  s=$(spec "$data/$t")
  nv=$("$specl2" info "$data/$t" --json --largest-component | jq .vertices)
  ex=$("$specl2" distance "$r" "$s" -n $K --exhaustive --json)
  f3=$("$specl2" distance "$r" "$s" -n $K --n0 3 --json)
  f4=$("$specl2" distance "$r" "$s" -n $K --n0 4 --json)
  jq -rn --arg t "$t" --arg nv "$nv" --argjson ex "$ex" --argjson f3 "$f3" --argjson f4 "$f4" '
    def err(f): (($ex.distance - f.distance) / $ex.distance);
    "| \($t) | \($nv) | \($ex.distance|.*1e6|round/1e6) | \($ex.timings.search_s|.*100|round/100) | \($f3.distance|.*1e6|round/1e6) | \($f3.timings.search_s|.*1000|round/1000) | \(err($f3)|.*1e4|round/1e4) | \($f4.distance|.*1e6|round/1e6) | \($f4.timings.search_s|.*1000|round/1000) | \(err($f4)|.*1e4|round/1e4) |"'
done
