# The pipeline with every pose returned for each factory of pv22.py named ($PVW: the
# verifier file of `pv` / `pv_noguard`) on N + NEG frames of SEED; count with
# python docs/experiments/s18/sweep.py F.json:THRESHOLD or s22/combine.py
set -x
N=${N:-300}; NEG=${NEG:-300}; SEED=${SEED:-800000}; OUT=${OUT:-/tmp/lp-s22}
mkdir -p "$OUT"
for f in "$@"; do
PYTHONPATH=docs/experiments/s22 /work/venv/bin/ledgepose bench pipeline --n $N --negatives $NEG --seed $SEED --runtimes onnx --threads 1 --warmup 10 --estimator pv22:$f --cache ${CACHE:-/work/runs/bp_${SEED}_${N}_${NEG}.npz} --quiet --out $OUT/pv22_${SEED}_$f.json
done
