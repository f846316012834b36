import sys

import numpy as np
import torch

sys.path.insert(0, 'docs/experiments/s25')
from proto_fit import ProfNet, evaluate

net = ProfNet(6, 48)
net.load_state_dict(torch.load(sys.argv[1], weights_only=True))
net.eval()
for a in sys.argv[2:]:
    n, f = a.split('=')
    d = dict(np.load(f))
    ok = d['ok']
    print(n, len(ok), 'any@k', [round(ok[:, :k].any(1).mean(), 3) for k in (1, 2, 3, 8)])
    evaluate(net, d, n)
