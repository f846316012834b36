"""Cross-section profile re-ranking experiment (session 25)."""
import multiprocessing as mp
import sys
import time

import cv2
import numpy as np
import torch

L = 192
K = 8


def profile(img, c, theta, nadir=None):
    """(6, L) float32 profile of crop image `img` across direction theta (rad) at centre c;
    returns (prof, n, flip) where offsets d = v - L/2 along n * flip."""
    t = np.array([np.cos(theta), np.sin(theta)])
    n = np.array([-t[1], t[0]])
    flip = 1.0
    if nadir is not None and np.dot(np.asarray(nadir) - c, n) > 0:
        flip = -1.0
    n = n * flip
    h, w = img.shape
    lu = int(np.ceil(np.hypot(h, w)))
    u = np.arange(lu) - lu / 2
    d = np.arange(L) - L / 2
    X = (c[0] + d[:, None] * n[0] + u[None, :] * t[0]).astype(np.float32)
    Y = (c[1] + d[:, None] * n[1] + u[None, :] * t[1]).astype(np.float32)
    s = cv2.remap(img.astype(np.float32), X, Y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                  borderValue=float('nan'))
    valid = np.isfinite(s)
    vals = img[np.isfinite(img)]
    p10, p50, p90 = np.percentile(vals, [10, 50, 90])
    s = (s - p50) / max(p90 - p10, 1e-4)
    with np.errstate(all='ignore'):
        import warnings
        warnings.simplefilter('ignore')
        med = np.nanmedian(s, 1)
        thirds = [np.nanmedian(s[:, k * lu // 3:(k + 1) * lu // 3], 1) for k in range(3)]
        std = np.nanstd(s, 1)
    vf = valid.mean(1)
    ch = [med, *thirds, std]
    ch = [np.where(np.isfinite(x), x, 0.0) for x in ch]
    ch = [np.where(np.isfinite(med), x, 0.0) for x in ch]
    ch.append(vf)
    return np.stack(ch).astype(np.float32), n


def offset(line, c, n):
    p1 = np.array(line[:2], float)
    p2 = np.array(line[2:], float)
    tt = p2 - p1
    tt /= max(np.linalg.norm(tt), 1e-9)
    p = p1 + np.dot(c - p1, tt) * tt
    return float(np.dot(p - c, n))


_EST = None


def one_pipe(args):
    global _EST
    seed, i = args
    from dataclasses import replace

    from ledgepose.geometry import estimate

    import ledgepose as lp
    from ledgepose.bench.pipeline import _PRESETS_382
    from ledgepose.pipeline import PipelineConfig
    from ledgepose.synth.thermal import render_scene
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    if _EST is None:
        _EST = lp.LedgePoseEstimator.from_pretrained(threads=1,
                                                     config=PipelineConfig(min_score=0.0))
    sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
    dets = _EST.detector(sc.frame)
    if not dets:
        return None
    g = _EST.geometry_config
    g = replace(g, alternatives=K, search=replace(g.search, alternative_max_gap=1e9))
    pose, dbg = estimate(sc.frame, dets[0].box, camera=sc.camera, altitude_m=sc.altitude_m,
                         config=g, prior_deg=dets[0].angle_deg, return_debug=True)
    return core(seed, i, sc, pose, dbg)


def one(args):
    seed, i = args
    from ledgepose.geometry import GeometryConfig, SearchConfig, estimate

    from ledgepose.synth.thermal import render_scene, scene_seed
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    sc = render_scene(scene_seed(seed, i), negative=False)
    pose, dbg = estimate(sc.frame, sc.ledge.box, camera=sc.camera, altitude_m=sc.altitude_m,
                         config=GeometryConfig(alternatives=K,
                                               search=SearchConfig(alternative_max_gap=1e9)),
                         return_debug=True)
    return core(seed, i, sc, pose, dbg)


def core(seed, i, sc, pose, dbg):
    tr = sc.ledge
    if pose is None or dbg.get('crop_image') is None:
        return None
    img = dbg['crop_image']
    o = np.asarray(dbg['crop_origin'], float)
    h, w = img.shape
    c = np.array([(w - 1) / 2, (h - 1) / 2])
    nad = dbg.get('nadir_crop')
    tedges = [np.asarray(e, float) - np.r_[o, o] for e in tr.edges]
    rng = np.random.default_rng([seed, i, 5])
    th_true = np.radians(tr.orientation_deg)
    # training profile: true angle + N(0, 1 deg), centre jittered a little
    th_j = th_true + np.radians(rng.normal(0, 1.0))
    cj = c + rng.normal(0, 3.0, 2)
    ptr, ntr = profile(img, cj, th_j, nad)
    ytr = sorted(offset(e, cj, ntr) for e in tedges)
    # eval profile: the best pair's angle
    e0 = np.asarray(dbg['edges_crop'], float)
    th_b = np.mean([np.arctan2(e[3] - e[1], e[2] - e[0]) for e in e0])
    # average two edges' angles properly (mod pi)
    a = [np.arctan2(e[3] - e[1], e[2] - e[0]) for e in e0]
    th_b = 0.5 * np.angle(np.exp(2j * a[0]) + np.exp(2j * a[1]))
    pev, nev = profile(img, c, th_b, nad)
    yev = sorted(offset(e, c, nev) for e in tedges)
    cands = [(dbg['edges_crop'], pose)] + [(d['edges_crop'], d['pose'])
                                           for d in dbg['alternatives']]
    cd, ok = [], []
    for ec, p in cands:
        ec = np.asarray(ec, float)
        cd.append(sorted(offset(e, c, nev) for e in ec))
        eo = abs((p.orientation_deg - tr.orientation_deg + 90) % 180 - 90)
        ew = abs(p.width_m - tr.width_m) / tr.width_m
        ok.append(eo < 2 and ew < 0.1)
    nc = len(cd)
    cdp = np.full((K, 2), np.nan)
    cdp[:nc] = cd
    okp = np.zeros(K, bool)
    okp[:nc] = ok
    return dict(i=i, ptr=ptr, ytr=np.array(ytr), pev=pev, yev=np.array(yev), cd=cdp, ok=okp,
                nc=nc, w=tr.width_px)


def collect(seed, n, out, fn=one):
    t0 = time.time()
    with mp.Pool(2) as pool:
        res = []
        for k, r in enumerate(pool.imap(fn, [(seed, i) for i in range(n)], chunksize=8)):
            res.append(r)
            if k % 500 == 0:
                print(k, time.time() - t0, flush=True)
    res = [r for r in res if r is not None]
    np.savez_compressed(out, **{k: np.stack([r[k] for r in res]) for k in res[0]})
    print('done', len(res), time.time() - t0)


if __name__ == '__main__':
    collect(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3],
            one_pipe if len(sys.argv) > 4 and sys.argv[4] == 'pipe' else one)
