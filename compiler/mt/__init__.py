"""The mode-transition study of the seed paper (section V): strategies, cases, metrics, figures.

Modules, in the order a reader meets them:
    cases.py    the strategies (BC, TCRL, TCRL-ADFC), the nominal case, the Table 3 cases and
                the Fig 16 observer-check cases, as parameter sets of
                PSHEV.Scenarios.ModeTransition; the paper's printed numbers
    metrics.py  |jerk| max, A_RMS (ISO 2631-1 W_d-weighted running RMS), improvements, the
                dominant jerk frequency, the observer error
    study.py    runs (strategy x case) on a compiled model, with a progress bar, one CSV per run
    report.py   the Table 4 analogue as text and JSON
    figures.py  the paper's figures (Figs 16-26) as PNG files (matplotlib, Agg backend)
The command is `pshev mt` (pshev_dsl/commands/mt.py); docs/mt.md explains the whole study.
"""
