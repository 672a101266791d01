"""`softarm validate`: how far each cheaper level is from the FE ground truth on the paper's trajectories (`run`),
and its figures (`figures`). Imported by module path: this package re-exports nothing."""

__all__: list[str] = []
