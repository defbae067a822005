"""Analysis scripts over the committed results in ``experiments/results/``.

Each is run from the repository root as a module and takes the results directory it reads
(and writes) as an option, e.g. ``python -m experiments.analysis.sweep_compare --help``.
"""
