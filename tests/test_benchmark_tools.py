"""tools/det_cost.py's candidate count (the benchmarks' own tests are in
tests/benchmarks/)."""
import torch

import tiny


def test_det_cost_counts_the_candidates_that_reach_nms():
    """Cells whose heatmap score passes the threshold, within the top-k
    of each task, summed over the tasks."""
    from types import SimpleNamespace
    det_cost = tiny.load_tool('det_cost')
    logit = torch.logit(torch.tensor(0.3)).item()
    low = torch.logit(torch.tensor(0.05)).item()

    def heatmap(n_high):
        hm = torch.full((1, 2, 4, 5), low)
        hm.view(-1)[:n_high] = logit
        return [dict(heatmap=hm)]

    outs = (heatmap(3), heatmap(9))  # the second task: 9 pass, top-6 kept

    def det_head(feats):
        return outs

    det_head.bbox_coder = SimpleNamespace(max_num=6, score_threshold=0.1)

    class Model:

        def data_preprocessor(self, batch, training):
            return dict(inputs={}, data_samples=[])

        def __call__(self, inputs, samples, mode):
            assert mode == 'tensor'
            return dict(bev=torch.zeros(1))

        def det_feats(self, bev):
            return [bev]

    model = Model()
    model.det_head = det_head
    assert det_cost.candidates(model, None) == 3 + 6
