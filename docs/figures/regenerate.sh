#!/bin/sh
# Regenerates the figures of README.md and docs/ from the embedded configs and the committed gain sets:
#   cargo build --release && sh docs/figures/regenerate.sh
set -eu
bin=${IT2TRACK:-target/release/it2track}
out=docs/figures
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bin" sim --config paper/star --out "$work/star" >/dev/null
"$bin" sim --config paper/star-robust --gains configs/gains/tuned-star-monte-carlo.toml --out "$work/star-robust" >/dev/null
"$bin" sim --config paper/infinity-robust --gains configs/gains/tuned-infinity-monte-carlo.toml --out "$work/infinity-robust" >/dev/null
"$bin" plot --fis --out "$work/fis" >/dev/null
"$bin" tune --config tune/paper-star --out "$work/tune" >/dev/null
"$bin" plot "$work/tune" >/dev/null
"$bin" study monte-carlo --config paper/star-robust --gains table2 --gains tuned-star --gains tuned-star-monte-carlo --gains kanayama-star-monte-carlo --out "$work/mc" >/dev/null
cp "$work/star/plots/path.png" "$out/star-table2-path.png"
cp "$work/star-robust/plots/path.png" "$out/star-robust-tuned-path.png"
cp "$work/star-robust/plots/errors.png" "$out/star-robust-tuned-errors.png"
cp "$work/star-robust/plots/wheels.png" "$out/star-robust-tuned-wheels.png"
cp "$work/infinity-robust/plots/path.png" "$out/infinity-robust-tuned-path.png"
cp "$work/infinity-robust/plots/mse.png" "$out/infinity-robust-tuned-mse.png"
cp "$work/fis/fis-footprint.png" "$work/fis/fis-surface.png" "$out/"
cp "$work/tune/plots/convergence.png" "$out/paper-star-convergence.png"
cp "$work/mc/plots/monte-carlo.png" "$out/star-robust-monte-carlo.png"
"$bin" study it2-vs-type1 --runs 200 --out "$work/t1" >/dev/null
cp "$work/t1/plots/it2-vs-type1.png" "$out/star-robust-it2-vs-type1.png"
"$bin" study physics --out "$work/physics" >/dev/null
cp "$work/physics/plots/physics-star.png" "$out/physics-star.png"
cp "$work/physics/plots/physics-star-robust.png" "$out/physics-star-robust.png"
"$bin" study tuners --config tune/paper-star --seeds 5 --out "$work/tuners" >/dev/null
cp "$work/tuners/plots/study-tuners.png" "$out/study-tuners.png"
