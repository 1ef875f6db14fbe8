# Control: the BEV fed to ScopeHead is zeroed, so its BEV tokens (patch
# embedding bias plus position) carry no information; same parameter
# count, cost, samples and frames as the parent. Against the parent it
# isolates what the BEV content adds.
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(zero_bev=True)
