# The thirty-first session's verifier refits (the pipeline chooses among three pairs of
# each box, PipelineConfig.pair_alternatives; the shipped verifier was fitted on the best
# pair only): on the poses of the 288x384 fine-tune ($DET, docs/experiments/s30), and as a
# control on the shipped detector's, each with --alternatives 3 on a third of the shipped
# recipe's frames; then each through the pipeline on the tuning (800000) and held-out
# (950000) frames, every pose returned (docs/experiments/s23/eval.sh), counted with
# docs/experiments/s22/combine.py at the threshold each fit prints.
set -ex
DET=${DET:-/work/runs/s30_384_best.pt}; R=${R:-/work/runs}; OUT=${OUT:-/tmp/lp-s31}
FIT="--n 12000 --negatives 24000 --seed 1600000 --val-n 1000 --val-negatives 4000
     --val-seed 1500000 --workers 2 --threads 2 --patch --alternatives 3"
LP=/work/venv/bin/ledgepose
date
$LP train pose-verifier $FIT --detector "$DET" --cache $R/s31pv384_cache.npz --out $R/s31pv384.pt
date
for s in 800000 950000; do
  DETW=$DET PVW=$R/s31pv384.pt OUT=$OUT TAG=_pv384 SEED=$s bash docs/experiments/s23/eval.sh detw
done
date
$LP train pose-verifier $FIT --cache $R/s31pvctl_cache.npz --out $R/s31pvctl.pt
date
for s in 800000 950000; do
  PVW=$R/s31pvctl.pt OUT=$OUT TAG=_pvctl SEED=$s bash docs/experiments/s23/eval.sh shipped
done
date
