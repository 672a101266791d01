"""`softarm calibrate`: the reduced model fitted on FE samples (`static`), the model in time fitted on FE transients
(`in_time`), and the calibration figure (`figures`). Imported by module path: this package re-exports nothing."""

__all__: list[str] = []
