"""Offline speech evaluation: eval sets, their scoring, and the synthetic noises benchmarks mix.

``evalset`` generates the tune / held-out eval sets (make speech-evalset), ``scoring`` reads a
manifest and computes WER, IER, false activations, latency and the DET, ``runner`` runs one
manifest row through a ``SpeechPipeline``, ``household_noise`` and ``walking_noise`` make the
noises of the benchmarks that the eval set does not have. The voice process's own modules
import nothing from here (tests/speech/test_device_imports.py keeps it so); the command line's
parser takes the manifest format's text from ``scoring`` for ``eval-speech --help``, and
``exovoice eval-speech`` imports the rest when it runs.
"""
