"""``vidforecast batch``: a folder of clips, on local worker processes or on Ray."""

ENGINES = ("local", "ray")  # what hands the clips out (batch --engine)
