"""Identification: (force, point C) time series -> continuous-time transfer function [SI].

The names of the identification, gathered from the modules that hold them by job (every name
importable from here before the split still is):

- :mod:`flexgripper.control.experiments`: the data type (:class:`ExperimentData`, its
  time-grid convention) and simulated experiments (:func:`run_experiment`);
- :mod:`flexgripper.control.recorded`: data from an MCAP recording (:func:`load_recording`,
  :func:`recorded_spec`);
- :mod:`flexgripper.control.era`: the fit (:func:`identify`, the method described in its
  docstring; :func:`markov_parameters`, :func:`frequency_hints`, :func:`nrmse`), in steps:
  :mod:`flexgripper.control.markov` (Markov parameters and ERA),
  :mod:`flexgripper.control.aliasing` (continuous poles and the aliasing branch) and
  :mod:`flexgripper.control.refinement` (the output-error refinement);
- :mod:`flexgripper.control.modal_tf`: the modal model the fit simulates (private);
- :mod:`flexgripper.control.identified`: the result (:class:`IdentificationResult`,
  :class:`Pole`, :class:`Fit`, :func:`plain`) and its YAML file (:func:`save_identified`,
  :func:`load_identified`, :data:`FORMAT`, :data:`VERSION`);
- :mod:`flexgripper.control.compare`: the result against the mechanism model
  (:func:`compare_with_model`, :func:`model_frequency_response`).
"""

from __future__ import annotations

from .compare import Comparison, ComparisonRow, compare_with_model, model_frequency_response
from .era import (MARKOV_LENGTH, MARKOV_LENGTH_MAX, METHOD, frequency_hints, identify,
                  markov_parameters, nrmse)
from .experiments import ExperimentData, run_experiment
from .identified import (FORMAT, VERSION, Fit, IdentificationResult, Pole, load_identified,
                         plain, save_identified)
from .recorded import load_recording, recorded_spec

__all__ = ["ExperimentData", "run_experiment", "load_recording", "identify",
           "IdentificationResult", "Pole", "Fit", "Comparison", "ComparisonRow",
           "compare_with_model",
           "save_identified", "load_identified", "nrmse", "markov_parameters",
           "model_frequency_response", "FORMAT"]

# importable from here as before the split, and (as before) not in __all__
_ALSO_EXPORTED = (MARKOV_LENGTH, MARKOV_LENGTH_MAX, METHOD, VERSION, frequency_hints, plain,
                  recorded_spec)
