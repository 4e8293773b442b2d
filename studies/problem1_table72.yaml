# Problem 1 (thesis Sections 6.1 and 7.1): reproduce Table 7.2 from the three starts, with a
# Monte-Carlo over noise seeds and two baselines taking the same number of samples.
# optsample run problem1_table72 [--quick]   (the default study of `optsample run`)
#
# Every value of this study is the problem1 schema's default: Table 7.1's true and a-priori values,
# Table 7.2's three starts, and each value the thesis leaves open with its reason, declared once in
# optsample/experiments/problem1.py (SCHEMA). A study file sets only what differs from the schema,
# each value with its reason; `optsample run` writes the resolved values to config.yaml.
kind: problem1                   # the experiment module optsample.experiments.problem1
description: "Table 7.2: greedy D-optimal from three starts, 20 noise seeds, two baselines"  # shown to the reader

fit:
  trust:
    rule: relative-std           # reproduction: hand over once every CRLB std < 10 % (the localised default engages ~130 steps earlier; from (20, 20) its Monte-Carlo met the targets in 12 of 20 seeds, docs/robust.md)
