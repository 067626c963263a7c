"""Identification of the device's transfer function and the closed-loop controller.

- ``excitation``: force signals for experiments (step, chirp, PRBS) inside the elastic limit;
- ``identification``: (force, point C) time series -> ``control.TransferFunction``, saved to
  and loaded from YAML -- a facade over ``experiments`` (the data, simulated experiments),
  ``recorded`` (data from a recording), ``era`` (the fit, in steps: ``markov``,
  ``aliasing``, ``refinement``), ``modal_tf`` (its modal model),
  ``identified`` (the result and its YAML file) and ``compare`` (against the model);
- ``controller``: transfer function -> discrete control law -> force command.
"""
