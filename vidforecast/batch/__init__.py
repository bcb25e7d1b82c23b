"""``vidforecast batch``: a folder of clips, on local worker processes or on Ray."""

from enum import StrEnum


class Engine(StrEnum):
    """What hands the clips out (``batch --engine``)."""

    LOCAL = "local"
    RAY = "ray"


ENGINES = tuple(e.value for e in Engine)
