# Seed 2 of table1_long (session 8: the earlier seeds' run folders were lost
# with the machine; their figures are in docs/results/table1_long.md).
_base_ = ['./table1_long.py']
seeds = [2]
