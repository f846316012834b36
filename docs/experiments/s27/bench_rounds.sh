# Interleaved pipeline-bench rounds: the tree at $BASE_TREE (its own venv $BASE_VENV; the
# session's starting commit checked out there) against this tree, onnxruntime, 1 and 2
# processes, R rounds; tables to $OUT/round_{base,new}_R.txt
R=${R:-2}; OUT=${OUT:-/tmp/lp-s27}; mkdir -p "$OUT"
for r in $(seq "$R"); do
  for side in base new; do
    if [ $side = base ]; then T=$BASE_TREE; V=$BASE_VENV; else T=.; V=/work/venv; fi
    (cd "$T" && "$V/bin/ledgepose" bench pipeline --n 300 --negatives 100 --threads 1 \
        --processes 2 --runtimes onnx --cache /work/runs/bp_900000_300_100.npz --quiet \
        --out "$OUT/round_${side}_$r.json") > "$OUT/round_${side}_$r.txt" 2>&1
    echo "round $r $side"; grep "^| onnx" "$OUT/round_${side}_$r.txt"
  done
done
