from __future__ import annotations

import pytest
import torch

from ledgepose.train.autocast import choose_bf16, measure_autocast


def _net():
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3, padding=1), torch.nn.BatchNorm2d(8),
                               torch.nn.ReLU(), torch.nn.Conv2d(8, 4, 3, padding=1))


def test_fixed_modes_do_not_measure():
    net = _net()
    logs = []
    assert choose_bf16("on", net, (2, 3, 16, 16), logs.append) == (True, {})
    assert choose_bf16("off", net, (2, 3, 16, 16), logs.append) == (False, {})
    assert choose_bf16(True, net, (2, 3, 16, 16), logs.append) == (True, {})
    assert logs == []
    with pytest.raises(ValueError, match="bf16 must be one of"):
        choose_bf16("fast", net, (2, 3, 16, 16))


def test_auto_measures_and_restores_the_model():
    net = _net().eval()
    before = {k: v.clone() for k, v in net.state_dict().items()}
    logs = []
    use, t = choose_bf16("auto", net, (2, 3, 16, 16), logs.append)
    assert use == (t["bf16"] < 0.95 * t["fp32"]) and t["fp32"] > 0 and t["bf16"] > 0
    assert len(logs) == 1 and "autocast check" in logs[0]
    # BatchNorm's running statistics and the weights are as before; no gradients left
    for k, v in net.state_dict().items():
        assert torch.equal(v, before[k]), k
    assert all(p.grad is None for p in net.parameters()) and not net.training
    assert set(measure_autocast(net, (1, 3, 8, 8), steps=1)) == {"fp32", "bf16"}


class _TwoInputs(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.conv = torch.nn.Conv2d(2, 4, 3, padding=1)
        self.fc = torch.nn.Linear(4 + 5, 1)

    def forward(self, x, feats):
        return self.fc(torch.cat([self.conv(x).mean((2, 3)), feats], 1))


def test_extra_inputs_are_passed_after_the_image():
    net = _TwoInputs()
    logs = []
    use, t = choose_bf16("auto", net, (3, 2, 8, 8), logs.append, extra=(torch.zeros(3, 5),))
    assert use == (t["bf16"] < 0.95 * t["fp32"]) and len(logs) == 1
    assert all(p.grad is None for p in net.parameters())
    with pytest.raises(TypeError):   # without the features the model cannot run
        measure_autocast(net, (3, 2, 8, 8), steps=1)
