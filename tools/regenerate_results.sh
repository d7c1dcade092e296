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
# The headroom and bias-variance tables carry the shipped Ours' and uniform denoisers;
# HEADROOM_PREVIOUS="label=weights" adds a row for another (a previously shipped one, say).
# (Until 2026-12-24 the row of `runs/spp-error-map-views`' Ours' denoiser was there by default;
# that run is at commit 016f58c.)
#
# docs/results holds exactly the files the steps below write, each listed on its step's
# `# writes:` line (xtask/tests/tidy_tree.rs checks the directory against those lines).
set -eu
X=./target/release/xtask
OUT=docs/results
steps=${*:-"table1 store-table1 control oracle table2 table3 convergence headroom outside bench equal-time"}
cargo build --release -p xtask
for step in $steps; do
    echo "== $step"
    case $step in
    table1)
        # writes: table1.md table1.csv per-view.csv index.md table1-oidn.csv
        # writes: fig5-relative-rmse.png fig6-eq-histogram.png fig7-grid.png fig8-maps.png map-vs-error.png
        tmp=$(mktemp -d)
        $X reproduce-table1 --out $OUT --export-inputs "$tmp/inputs"
        python3 tools/score_oidn.py "$tmp/inputs" --out "$tmp/oidn.csv"
        # keep the scores against the stores' references (store-table1's)
        { cat "$tmp/oidn.csv"; awk -F, 'NR > 1 && $5 == "store"' $OUT/table1-oidn.csv || true; } > "$tmp/all.csv"
        mv "$tmp/all.csv" $OUT/table1-oidn.csv
        rm -r "$tmp"
        $X reproduce-table1 --out $OUT ;;
    store-table1)
        # writes: table1-store-references.md (and appends to table1-oidn.csv)
        # the table a fresh clone prints before `cargo xtask ground-truth`: the stores'
        # references; OIDN's scores against them are appended to table1-oidn.csv (each score
        # names its reference, so neither table reads the other's)
        tmp=$(mktemp -d)
        $X reproduce-table1 --store-references --out "$tmp" --export-inputs "$tmp/inputs"
        python3 tools/score_oidn.py "$tmp/inputs" --out "$tmp/oidn.csv"
        { awk -F, 'NR == 1 || $5 != "store"' $OUT/table1-oidn.csv; tail -n +2 "$tmp/oidn.csv"; } > "$tmp/all.csv"
        mv "$tmp/all.csv" $OUT/table1-oidn.csv
        $X reproduce-table1 --store-references --out "$tmp" --outside $OUT/table1-oidn.csv
        cp "$tmp/table1.md" $OUT/table1-store-references.md
        rm -r "$tmp" ;;
    control)
        # writes: table1-one-denoiser-ours.md
        tmp=$(mktemp -d)
        $X reproduce-table1 --one-denoiser ours --out "$tmp"
        cp "$tmp/table1.md" $OUT/table1-one-denoiser-ours.md
        rm -r "$tmp" ;;
    oracle)
        # writes: oracle-map.md oracle-map.csv
        $X oracle-map --out $OUT ;;
    table2)
        # writes: table2.md
        $X reproduce-table2 --out $OUT ;;
    table3)
        # writes: table3.md
        $X reproduce-table3 --out $OUT ;;
    convergence)
        # writes: convergence.csv fig10-convergence.png
        $X convergence --out $OUT ;;
    headroom)
        # writes: headroom.md headroom.csv headroom.png headroom-oidn.csv
        # writes: bias-variance.md bias-variance.csv bias-variance-oidn.csv
        set -- --denoiser "dasr Ours' (shipped)=models/default/denoiser-ours.safetensors"
        previous=${HEADROOM_PREVIOUS-}
        if [ -n "$previous" ]; then set -- "$@" --denoiser "$previous"; fi
        set -- "$@" --denoiser "dasr uniform (shipped)=models/default/denoiser-uniform.safetensors"
        tmp=$(mktemp -d)
        $X headroom --bias-variance --out $OUT --export "$tmp" "$@"
        python3 tools/score_oidn.py "$tmp" --out $OUT/headroom-oidn.csv --bias-variance $OUT/bias-variance-oidn.csv
        rm -r "$tmp"
        $X headroom --bias-variance --out $OUT "$@" ;;
    outside)
        # writes: outside.md outside.csv outside-8spp.md outside-8spp.csv outside-16spp.md outside-16spp.csv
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
        # writes: bench.md bench.csv bench.png
        $X bench --out $OUT ;;
    equal-time)
        # writes: equal-time.md equal-time.csv equal-time.png
        # dasr against uniform + OIDN at equal wall time (needs `pip install pyoidn`); the
        # references are cached in results/equal-time, so a rerun renders none. The committed
        # run: EQUAL_TIME="--sizes 128x128 --ref-spp 512 --budgets 4,8,16"
        # shellcheck disable=SC2086
        $X bench --equal-time --out results/equal-time ${EQUAL_TIME-}
        for f in equal-time.md equal-time.csv equal-time.png; do cp results/equal-time/$f $OUT/$f; done ;;
    *)
        echo "unknown step $step" >&2; exit 2 ;;
    esac
done
