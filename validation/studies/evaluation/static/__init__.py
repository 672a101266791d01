"""The static evaluation (`softarm evaluate`): one episode per target on the reduced and the FE model (`run`), the
model-based rollouts (`controllers`) and the tracking figures (`figures`). Imported by module path."""

__all__: list[str] = []
