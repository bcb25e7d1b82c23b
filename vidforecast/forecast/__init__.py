"""The forecasters (2CH-TR, siMLPe), their weights and ONNX form, the still gate and the forecasts of one track."""

RUN_MODELS = ("2chtr", "simlpe")  # `run --model`: the shipped SMPL + translation forecasters (weights.RUN_WEIGHTS)
