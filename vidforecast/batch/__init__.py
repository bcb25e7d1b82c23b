"""``vidforecast batch``: a folder of clips, on local worker processes or on Ray."""
