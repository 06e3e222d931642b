"""Training the embedding engine's command model from synthetic speech (``make
train-speech``): corpus texts, voices, augmentation, features, the head and its thresholds.
Build-time only: nothing here runs on the appliance."""
