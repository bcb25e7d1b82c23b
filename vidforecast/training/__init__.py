"""Training the forecaster: windows, occlusion masks, the loop and the command."""
