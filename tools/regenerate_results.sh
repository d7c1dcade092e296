#!/bin/sh
# Regenerates every committed table and figure under docs/results/ from the shipped weights
# (models/default), in the order a reader meets them. Run after `cargo xtask dataset` and
# `cargo xtask ground-truth --max-half-spp 32768` (the committed references), from the
# repository root, with `pip install pyoidn openexr numpy safetensors` for the OIDN rows: OIDN
# is scored afresh on the exact inputs each table uses, against the current references.
#
#     sh tools/regenerate_results.sh            # everything (not yet timed end to end)
#     sh tools/regenerate_results.sh table1     # only the steps named
#
# HEADROOM_PREVIOUS="label=weights.safetensors" adds a row for another denoiser (the previously
# shipped one, say) to the headroom and bias-variance tables beside the shipped two.
set -eu
X=./target/release/xtask
OUT=docs/results
steps=${*:-"table1 store-table1 control oracle table2 table3 convergence headroom outside bench"}
cargo build --release -p xtask
for step in $steps; do
    echo "== $step"
    case $step in
    table1)
        tmp=$(mktemp -d)
        $X reproduce-table1 --out $OUT --export-inputs "$tmp/inputs"
        python3 tools/score_oidn.py "$tmp/inputs" --out "$tmp/oidn.csv"
        # keep the scores against the stores' references (store-table1's)
        { cat "$tmp/oidn.csv"; grep ',store$' $OUT/table1-oidn.csv || true; } > "$tmp/all.csv"
        mv "$tmp/all.csv" $OUT/table1-oidn.csv
        rm -r "$tmp"
        $X reproduce-table1 --out $OUT ;;
    store-table1)
        # the table a fresh clone prints before `cargo xtask ground-truth`: the stores'
        # references; OIDN's scores against them are appended to table1-oidn.csv (each score
        # names its reference, so neither table reads the other's)
        tmp=$(mktemp -d)
        $X reproduce-table1 --store-references --out "$tmp" --export-inputs "$tmp/inputs"
        python3 tools/score_oidn.py "$tmp/inputs" --out "$tmp/oidn.csv"
        { grep -v ',store$' $OUT/table1-oidn.csv; tail -n +2 "$tmp/oidn.csv"; } > "$tmp/all.csv"
        mv "$tmp/all.csv" $OUT/table1-oidn.csv
        $X reproduce-table1 --store-references --out "$tmp" --outside $OUT/table1-oidn.csv
        cp "$tmp/table1.md" $OUT/table1-store-references.md
        rm -r "$tmp" ;;
    control)
        tmp=$(mktemp -d)
        $X reproduce-table1 --one-denoiser ours --out "$tmp"
        cp "$tmp/table1.md" $OUT/table1-one-denoiser-ours.md
        rm -r "$tmp" ;;
    oracle)
        $X oracle-map --out $OUT ;;
    table2)
        $X reproduce-table2 --out $OUT ;;
    table3)
        $X reproduce-table3 --out $OUT ;;
    convergence)
        $X convergence --out $OUT ;;
    headroom)
        set -- --denoiser "dasr Ours' (shipped)=models/default/denoiser-ours.safetensors"
        if [ -n "${HEADROOM_PREVIOUS:-}" ]; then set -- "$@" --denoiser "$HEADROOM_PREVIOUS"; fi
        set -- "$@" --denoiser "dasr uniform (shipped)=models/default/denoiser-uniform.safetensors"
        tmp=$(mktemp -d)
        $X headroom --bias-variance --out $OUT --export "$tmp" "$@"
        python3 tools/score_oidn.py "$tmp" --out $OUT/headroom-oidn.csv --bias-variance $OUT/bias-variance-oidn.csv
        rm -r "$tmp"
        $X headroom --bias-variance --out $OUT "$@" ;;
    outside)
        python3 tools/outside_eval.py scenes/outside/*.toml scenes/textured_room.toml --out results/outside
        cp results/outside/outside-default.md $OUT/outside.md
        cp results/outside/outside-default.csv $OUT/outside.csv
        # the same at larger budgets: how the map's gain and the gap to OIDN move with spp
        for spp in 8 16; do
            python3 tools/outside_eval.py scenes/outside/*.toml scenes/textured_room.toml --out results/outside --spp $spp
            cp results/outside/outside-default.md $OUT/outside-${spp}spp.md
            cp results/outside/outside-default.csv $OUT/outside-${spp}spp.csv
        done ;;
    bench)
        $X bench --out $OUT ;;
    *)
        echo "unknown step $step" >&2; exit 2 ;;
    esac
done
