"""init_by_name: a module's initial weights depend on its name and the
seed, not on the modules built before it; PyTorch's own initialisers run
children first, as at construction."""
from types import SimpleNamespace

import torch
from torch import nn

from projects.bevscope.engine.hooks import PairedInitHook, init_by_name


class Model(nn.Module):

    def __init__(self, extra):
        super().__init__()
        if extra:  # built first: shifts the global generator
            self.extra = nn.Linear(16, 16)
        self.encoder = nn.Sequential(nn.Conv2d(3, 8, 3), nn.BatchNorm2d(8))
        self.attn = nn.MultiheadAttention(8, 2)


def weights(extra, seed, paired=True):
    torch.manual_seed(0)
    model = Model(extra)
    if paired:
        init_by_name(model, seed)
    return {
        k: v
        for k, v in model.state_dict().items()
        if k.startswith(('encoder', 'attn'))
    }


def test_shared_modules_start_alike_whatever_was_built_before():
    plain = weights(False, 0, paired=False), weights(True, 0, paired=False)
    assert not torch.equal(plain[0]['encoder.0.weight'],
                           plain[1]['encoder.0.weight'])
    a, b = weights(False, 0), weights(True, 0)
    for key in a:
        assert torch.equal(a[key], b[key]), key
    other = weights(False, 1)
    for key in ('encoder.0.weight', 'attn.in_proj_weight'):
        assert not torch.equal(a[key], other[key])
    # MultiheadAttention zeroes its out_proj bias after out_proj's own
    # init: the parent's initialiser runs last
    assert torch.count_nonzero(a['attn.out_proj.bias']) == 0
    assert torch.equal(a['encoder.1.weight'], torch.ones(8))


def test_the_global_generator_is_left_as_it_was():
    torch.manual_seed(3)
    model = Model(False)
    state = torch.get_rng_state()
    init_by_name(model, 0)
    assert torch.equal(torch.get_rng_state(), state)


def test_the_hook_draws_once():
    """runner.test() calls before_run again after training or loading;
    the hook must not draw the weights anew then."""
    torch.manual_seed(0)
    runner = SimpleNamespace(model=Model(False), seed=0)
    hook = PairedInitHook()
    hook.before_run(runner)
    with torch.no_grad():
        runner.model.encoder[0].weight.add_(1.0)  # "trained"
    trained = runner.model.encoder[0].weight.clone()
    hook.before_run(runner)
    assert torch.equal(runner.model.encoder[0].weight, trained)
