"""Speech to intent: capture, RNNoise denoising, endpointing, constrained recognition, wake word
and NLU, producing one event per utterance (see ``appliance.speech.pipeline``)."""
