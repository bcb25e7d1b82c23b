"""The forecasters (2CH-TR, siMLPe), their weights and ONNX form, the still gate and the forecasts of one track."""
