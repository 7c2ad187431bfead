#!/usr/bin/env bash
# The figure set of the 32^3 paper case (examples/taylor_green_paper.toml), without and with
# the sigma model (Delta = D_K).  Run from the repository root after the two runs:
#   sphles run examples/taylor_green_paper.toml -o runs/paper32_nosfs
#   sphles run examples/taylor_green_paper.toml -o runs/paper32_sigma_f1 \
#       --set 'sfs.model="sigma"' --set sfs.filter_width=1.0
# (snapshots at t = 6, 12, 14 and the end, t = 20).
set -euo pipefail
cd "$(dirname "$0")/../.."
SPHLES=${SPHLES:-.venv/bin/sphles}
A=${A:-runs/paper32_nosfs}
B=${B:-runs/paper32_sigma_f1}
OUT=docs/figures
"$SPHLES" analyze "$A"
"$SPHLES" analyze "$B"
# fig. 5a,b (energy.png), 5d (spectrum_t14.00.png), 6 (R_compare_t14.00.png), 8d (speed)
"$SPHLES" plot "$A" "$B" --labels "WCMFM" "WCMFM + SIGMA" -o "$OUT/energy.png" \
    --time 14 --slices R speed
# fig. 4a-d (tracers) and 4e,f (eta*, only the sigma run has it), before/after the peak
"$SPHLES" plot "$A" "$B" --labels "WCMFM" "WCMFM + SIGMA" -o "$OUT/energy.png" \
    --time 6 12 --slices tracer_id tracer_z0 eta_star
