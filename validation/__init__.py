"""Validation: the studies that check every level and controller against the FE ground truth (`studies`), the
pipeline that runs them end to end (`pipeline`), the benchmarks (`bench`) and the `softarm` command line (`cli`).

Its modules are applications of the three library packages and are imported by their path; this package re-exports
nothing, so that `softarm --help` imports no torch and no Exudyn.
"""

__all__: list[str] = []
