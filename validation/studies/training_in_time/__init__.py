"""Training in time, judged on the FE: the fidelity ladder (`ladder`: policies of every training level on the static
FE and the FE in time, and the gap in time) and training efficiency in time (`efficiency`: env steps to a threshold by
bisection over checkpoints). Imported by module path: this package re-exports nothing."""

__all__: list[str] = []
