"""`softarm measure`: the measurement file format (`format`: tip positions and step responses of an arm, read and
written with the row, column and reason of every refusal) and the simulated experiment on the FE ground truth that
writes such a file (`experiment`). Imported by module path: this package re-exports nothing."""

__all__: list[str] = []
