"""The recognizer: the embedded answer to "what is the object under mark k, and what
colour is it" (a VLM reasoner does this by itself).

* :mod:`~pipeline.recognize.crops` — what it sees of a mark (RGB, region, height; size);
* :mod:`~pipeline.recognize.model` — the CNN (plain torch);
* :mod:`~pipeline.recognize.recognizer` — the ``learned`` stage (and ``none``);
* :mod:`~pipeline.recognize.weights` — the safetensors file and its calibration;
* :mod:`~pipeline.recognize.training_data` / :mod:`~pipeline.recognize.train` —
  ``freegrasp train recognizer``; :mod:`~pipeline.recognize.train_records` a run's
  settings and report, :mod:`~pipeline.recognize.calibration` what its
  calibration computes, :mod:`~pipeline.recognize.model_card` what it writes beside the
  weights.

The shipped weights, their model card, report and confusion matrix are in
``pipeline/recognize/weights/``.
"""

from pipeline.recognize.recognizer import LearnedRecognizer, NoRecognizer
from pipeline.recognize.weights import RecognizerError

__all__ = ["LearnedRecognizer", "NoRecognizer", "RecognizerError"]
