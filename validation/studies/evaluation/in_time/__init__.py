"""The evaluation in time (`softarm evaluate --time`): the controllers in time (`controllers`), one episode on a plant
(`episodes`), the study (`run`), its result types (`results`) and its tables and figures (`figures`). Imported by
module path."""

__all__: list[str] = []
