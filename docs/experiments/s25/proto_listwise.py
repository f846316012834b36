"""Listwise variant: trained on the inference profile (best pair's angle) with the
position loss and a listwise loss over the candidates (learned rank bias)."""
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, 'docs/experiments/s25')
from proto_fit import L, ProfNet, soft_targets

K = 8


class Lw(nn.Module):
    def __init__(s, ch=48):
        super().__init__()
        s.net = ProfNet(6, ch)
        s.rank_bias = nn.Parameter(torch.zeros(K))
        s.gain = nn.Parameter(torch.ones(1))

    def cand(s, lg, cd, nc):
        ls = F.log_softmax(lg, -1)  # B,2,L
        p = cd + L / 2
        valid = torch.isfinite(p).all(-1) & (p >= 0).all(-1) & (p <= L - 1).all(-1)
        valid &= torch.arange(K)[None] < nc[:, None]
        p = torch.where(torch.isfinite(p), p, torch.zeros_like(p)).clamp(0, L - 1 - 1e-4)
        lo = p.floor().long()
        fr = p - lo
        vals = []
        for h in range(2):
            a = ls[:, h].gather(1, lo[..., h])
            b = ls[:, h].gather(1, (lo[..., h] + 1).clamp(max=L - 1))
            vals.append(a * (1 - fr[..., h]) + b * fr[..., h])
        s_ = s.gain * (vals[0] + vals[1]) + s.rank_bias[None]
        # candidates out of range get only the rank bias minus a penalty
        s_ = torch.where(valid, s_, s.rank_bias[None] - 20.0)
        s_ = torch.where(torch.arange(K)[None] < nc[:, None], s_, torch.full_like(s_, -1e9))
        return s_


def load(files):
    ds = [dict(np.load(f)) for f in files]
    cat = {k: np.concatenate([d[k] for d in ds]) for k in ('pev', 'yev', 'cd', 'ok', 'nc')}
    return cat


def scores(m, d):
    m.eval()
    with torch.no_grad():
        lg = m.net(torch.from_numpy(d['pev']))
        return m.cand(lg, torch.from_numpy(d['cd']).float(), torch.from_numpy(d['nc'])).numpy()


def evaluate(m, d, name):
    s = scores(m, d)
    ok = d['ok']
    ch = s.argmax(1)
    r = ok[np.arange(len(ok)), ch].mean()
    print(f"{name} first {ok[:, 0].mean():.3f} oracle {ok.any(1).mean():.3f} listwise {r:.3f} "
          f"bias {np.round(m.rank_bias.detach().numpy(), 2)} gain {m.gain.item():.2f}", flush=True)
    return r


def train(files, vals, out, epochs=20, bs=256, lr=2e-3, wl=1.0):
    torch.manual_seed(0)
    d = load(files)
    X = torch.from_numpy(d['pev'])
    Y = torch.from_numpy(d['yev']).float()
    T, okpos = soft_targets(Y)
    CD = torch.from_numpy(d['cd']).float()
    OK = torch.from_numpy(d['ok'])
    NC = torch.from_numpy(d['nc'])
    print('train', len(X), 'pos ok', okpos.float().mean().item(), flush=True)
    vd = [(n, dict(np.load(f))) for n, f in vals]
    m = Lw()
    opt = torch.optim.AdamW(m.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * (len(X) // bs)
    sch = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=steps)
    t0 = time.time()
    for ep in range(epochs):
        m.train()
        perm = torch.randperm(len(X))
        tot = 0
        for k in range(len(X) // bs):
            idx = perm[k * bs:(k + 1) * bs]
            x = X[idx] * torch.empty(len(idx), 1, 1).uniform_(0.7, 1.4)
            x[:, :5] += 0.02 * torch.randn_like(x[:, :5])
            lg = m.net(x)
            lp = -(T[idx] * F.log_softmax(lg, -1)).sum(-1).mean(-1)
            lp = (lp * okpos[idx]).sum() / okpos[idx].sum().clamp(min=1)
            s = m.cand(lg, CD[idx], NC[idx])
            ok = OK[idx].float()
            has = ok.sum(1) > 0
            tgt = ok / ok.sum(1, keepdim=True).clamp(min=1)
            ll = -(tgt * F.log_softmax(s, 1)).sum(1)
            ll = (ll * has).sum() / has.sum().clamp(min=1)
            loss = lp + wl * ll
            opt.zero_grad()
            loss.backward()
            opt.step()
            sch.step()
            tot += loss.item()
        print(f'ep {ep} loss {tot / (len(X) // bs):.3f} {time.time() - t0:.0f}s', flush=True)
        if ep % 5 == 4 or ep == epochs - 1:
            for n, v in vd:
                evaluate(m, v, n)
    torch.save(m.state_dict(), out)


if __name__ == '__main__':
    train(sys.argv[1].split(','), [(a.split('=')[0], a.split('=')[1]) for a in sys.argv[3:]],
          sys.argv[2])
