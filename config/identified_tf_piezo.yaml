# Identified transfer function: piezo voltage [V] -> C.x [m], 2 poles, continuous time
# from: paper_gripper_piezo: prbs experiment, 20000 samples of 0.0001 s (2 s), voltage 0 .. 10.53 V (offset 5.265 V, amplitude 5.265 V), peak stress 0.498 of yield
# regenerate: flexgripper identify config/gripper_piezo.yaml --experiment prbs --order 2 --dt 0.0001 -o config/identified_tf_piezo.yaml
# read it with flexgripper.control.identification.load_identified(path)
format: flexgripper/identified_tf
version: 1
input:
  name: piezo
  quantity: voltage
  unit: V
output:
  name: C.x
  quantity: displacement
  unit: m
units:
  numerator_denominator: descending powers of s [1/s]; G(s) in m/V
  frequency: Hz
  dc_gain: m/V
  sampling_period: s
order: 2
numerator: [0.00029036287807092067, 1455.0521853793164]
denominator: [1.0, 978.3509320462556, 2476876503.676786]
dc_gain: 5.874544747060954e-07
poles:
- frequency: 7920.859471806502
  damping_ratio: 0.009829071420087453
  real: -489.1754660231278
  imag: 49765.82372512513
fit:
  validation_nrmse_percent: 97.98827800294288
  estimation_nrmse_percent: 97.96087176204193
  validation: 'a second experiment: simulated prbs on paper_gripper_piezo (seed 1)'
  estimation_samples: 20000
  validation_samples: 20000
method: Markov parameters by least squares + ERA (python-control eigensys_realization) -> continuous poles
  (log z / dt, the branch nearest frequency_hint) -> output-error refinement of the continuous modal model,
  exact zero-order hold (scipy least_squares, variable projection); strictly proper
sampling_period: 0.0001
provenance:
  source: simulation
  mechanism: paper_gripper_piezo
  mechanism_file: gripper_piezo.yaml
  mechanism_sha256: 246c42bac1b6e449fc0e40dee7256e286b5b290a01ee7c20ddf5b7b0442eb2c6
  experiment:
    kind: prbs
    duration: 2.0
    clock_period: 0.0001
    seed: 0
    levels_rule: peak stress of the simulated response <= 0.5 x yield strength
    offset: 5.265294359879157
    amplitude: 5.265294359879157
    peak_force: 10.530588719758313
    peak_stress_ratio: 0.49759236234091403
    saturated_samples: 0
  sampling_period: 0.0001
  simulator: flexgripper.dynamics.Engine (2 of 70 modes integrated, static correction for the rest)
  identification:
    date: '2026-12-15T18:46:25+00:00'
    order: 2
    feedthrough: false
    markov_length: 500
    frequency_hint: [7921.697705375099, 37082.14227446331, 67462.59697964454, 117357.23493916633]
    start: the 2 poles of an order-6 ERA realization that carry most of the output
    estimation_samples: 20000
    software: flexgripper 0.1.0, python-control 0.10.2, scipy 1.17.1, numpy 2.4.6
  validation_data:
    source: simulation
    mechanism: paper_gripper_piezo
    mechanism_file: gripper_piezo.yaml
    mechanism_sha256: 246c42bac1b6e449fc0e40dee7256e286b5b290a01ee7c20ddf5b7b0442eb2c6
    experiment:
      kind: prbs
      duration: 2.0
      clock_period: 0.0001
      seed: 1
      levels_rule: peak stress of the simulated response <= 0.5 x yield strength
      offset: 5.265294359879157
      amplitude: 5.265294359879157
      peak_force: 10.530588719758313
      peak_stress_ratio: 0.49759236234091403
      saturated_samples: 0
    sampling_period: 0.0001
    simulator: flexgripper.dynamics.Engine (2 of 70 modes integrated, static correction for the rest)
notes: ['the fit''s residuals are correlated with the input (0.632, against 0.018 for white noise): the
    model''s structure misses something the data hold (another mode, a feedthrough: --order, --feedthrough),
    and the 95% intervals, which cover the noise alone, are too narrow', 'the mode at 7920.86 Hz is above
    the Nyquist frequency 5000 Hz: the samples see it ring at 2079.52 Hz and fix its frequency only modulo
    10000 Hz (frequency_hint placed it); its decay rate zeta w and gain they fix']
confidence:
  level: 0.95
  from: the fit's residuals
  f1:
    value: 7920.859471806502
    std: 0.0226902587316469
    low: 7920.814997149378
    high: 7920.903946713348
  zeta1:
    value: 0.009829071420087453
    std: 2.7075828831709795e-06
    low: 0.009823765766401983
    high: 0.009834379939268872
  dc_gain:
    value: 5.874544747060954e-07
    std: 1.0700002972797454e-10
    low: 5.87244745806535e-07
    high: 5.876642036056557e-07
