"""Identification: damper test data (formats, readers), Levenberg–Marquardt, RNN model training."""
