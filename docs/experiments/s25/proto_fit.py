import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

L = 192


class Block(nn.Module):
    def __init__(s, ch, d):
        super().__init__()
        s.c = nn.Conv1d(ch, ch, 3, padding=d, dilation=d)
        s.b = nn.BatchNorm1d(ch)

    def forward(s, x):
        return x + F.relu(s.b(s.c(x)))


class ProfNet(nn.Module):
    def __init__(s, cin=6, ch=48, dil=(1, 2, 4, 8, 16, 32, 1, 2)):
        super().__init__()
        s.inp = nn.Sequential(nn.Conv1d(cin, ch, 5, padding=2), nn.BatchNorm1d(ch), nn.ReLU())
        s.blocks = nn.Sequential(*[Block(ch, d) for d in dil])
        s.out = nn.Conv1d(ch, 2, 1)

    def forward(s, x):
        return s.out(s.blocks(s.inp(x)))


def soft_targets(y):
    """y (B, 2) offsets -> (B, 2, L) two-bin targets, mask (B,)"""
    pos = y + L / 2
    ok = (pos >= 0).all(1) & (pos <= L - 1).all(1)
    pos = pos.clamp(0, L - 1 - 1e-4)
    lo = pos.floor().long()
    fr = pos - lo
    t = torch.zeros(y.shape[0], 2, L)
    t.scatter_(2, lo[..., None], (1 - fr)[..., None])
    t.scatter_add_(2, (lo + 1).clamp(max=L - 1)[..., None], fr[..., None])
    return t, ok


def interp(ls, pos):
    """ls (L,), pos float array -> values (-inf outside)"""
    p = pos + L / 2
    out = np.full(p.shape, -np.inf)
    m = np.isfinite(p) & (p >= 0) & (p <= L - 1)
    lo = np.floor(p[m]).astype(int)
    hi = np.minimum(lo + 1, L - 1)
    fr = p[m] - lo
    out[m] = ls[lo] * (1 - fr) + ls[hi] * fr
    return out


def cand_scores(net, d):
    net.eval()
    with torch.no_grad():
        lg = net(torch.from_numpy(d['pev']))
        ls = F.log_softmax(lg, -1).numpy()
    cd = d['cd']
    s = np.stack([interp(ls[b, 0], cd[b, :, 0]) + interp(ls[b, 1], cd[b, :, 1])
                  for b in range(len(cd))])
    return s


def evaluate(net, d, name):
    s = cand_scores(net, d)
    ok = d['ok']
    nc = d['nc']
    valid = np.arange(ok.shape[1])[None] < nc[:, None]
    s = np.where(valid, s, -np.inf)
    res = {'first': ok[:, 0].mean(), 'oracle': ok.any(1).mean()}
    for lam in (0.0, 0.5, 1.0, 2.0, 4.0):
        ss = s - lam * np.arange(ok.shape[1])[None]
        ss = np.where(np.isfinite(ss), ss, -1e18)
        ch = ss.argmax(1)
        res[f'prof_l{lam}'] = ok[np.arange(len(ok)), ch].mean()
    print(name, ' '.join(f'{k} {v:.3f}' for k, v in res.items()), flush=True)
    return res


def train(trf, vals, out, epochs=20, ch=48, bs=256, lr=2e-3):
    torch.manual_seed(0)
    d = np.load(trf)
    X = torch.from_numpy(d['ptr'])
    Y = torch.from_numpy(d['ytr']).float()
    T, ok = soft_targets(Y)
    X, T = X[ok], T[ok]
    print('train', len(X), flush=True)
    vd = [(n, dict(np.load(f))) for n, f in vals]
    net = ProfNet(X.shape[1], ch)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * (len(X) // bs)
    sch = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=steps)
    t0 = time.time()
    for ep in range(epochs):
        net.train()
        perm = torch.randperm(len(X))
        tot = 0
        for k in range(len(X) // bs):
            idx = perm[k * bs:(k + 1) * bs]
            x = X[idx]
            x = x * torch.empty(len(x), 1, 1).uniform_(0.7, 1.4)
            x[:, :5] += 0.02 * torch.randn_like(x[:, :5])
            lg = net(x)
            loss = -(T[idx] * F.log_softmax(lg, -1)).sum(-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sch.step()
            tot += loss.item()
        print(f'ep {ep} loss {tot / (len(X) // bs):.3f} {time.time() - t0:.0f}s', flush=True)
        if ep % 5 == 4 or ep == epochs - 1:
            for n, v in vd:
                evaluate(net, v, n)
    torch.save(net.state_dict(), out)


if __name__ == '__main__':
    train(sys.argv[1], [(a.split('=')[0], a.split('=')[1]) for a in sys.argv[3:]], sys.argv[2])
