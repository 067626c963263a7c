# Identified transfer function: piezo force [N] -> C.x [m], 2 poles, continuous time
# from: paper_gripper: prbs experiment, 20000 samples of 0.0001 s (2 s), force 0 .. 0.02376 N (offset 0.01188 N, amplitude 0.01188 N), peak stress 0.498 of yield
# regenerate: flexgripper identify gripper --experiment prbs --order 2 --dt 0.0001 -o config/identified_tf.yaml
# read it with flexgripper.control.identification.load_identified(path)
format: flexgripper/identified_tf
version: 1
input:
  name: piezo
  quantity: force
  unit: N
output:
  name: C.x
  quantity: displacement
  unit: m
units:
  numerator_denominator: descending powers of s [1/s]; G(s) in m/N
  frequency: Hz
  dc_gain: m/N
  sampling_period: s
order: 2
numerator: [-0.0002316216799136319, 22423.547191769187]
denominator: [1.0, 111.63778452661812, 31164293.3843835]
dc_gain: 0.0007195268930116568
poles:
- frequency: 888.4822864135803
  damping_ratio: 0.009998907977647896
  real: -55.81889226330906
  imag: 5582.21977672413
fit:
  validation_nrmse_percent: 99.9728426619188
  estimation_nrmse_percent: 99.9731846148858
  validation: 'a second experiment: simulated prbs on paper_gripper (seed 1)'
  estimation_samples: 20000
  validation_samples: 20000
method: 'Markov parameters by least squares + ERA (python-control eigensys_realization) -> continuous
  poles (log z / dt, principal branch: below the Nyquist frequency) -> output-error refinement of the
  continuous modal model, exact zero-order hold (scipy least_squares, variable projection); strictly proper'
sampling_period: 0.0001
provenance:
  source: simulation
  mechanism: paper_gripper
  mechanism_file: gripper.yaml
  mechanism_sha256: 925e777303099aeb101452d0d51c09bfe00b4adb13545a62766c713e58dbcee1
  experiment:
    kind: prbs
    duration: 2.0
    clock_period: 0.0001
    seed: 0
    levels_rule: peak stress of the simulated response <= 0.5 x yield strength
    offset: 0.011881749028979871
    amplitude: 0.011881749028979871
    peak_force: 0.023763498057959742
    peak_stress_ratio: 0.4975923623409144
    saturated_samples: 0
  sampling_period: 0.0001
  simulator: flexgripper.dynamics.Engine (2 of 70 modes integrated, static correction for the rest)
  identification:
    date: '2026-12-15T16:32:57+00:00'
    order: 2
    feedthrough: false
    markov_length: 500
    frequency_hint: null
    start: the 2 poles of an order-6 ERA realization that carry most of the output
    estimation_samples: 20000
    software: flexgripper 0.1.0, python-control 0.10.2, scipy 1.17.1, numpy 2.4.6
  validation_data:
    source: simulation
    mechanism: paper_gripper
    mechanism_file: gripper.yaml
    mechanism_sha256: 925e777303099aeb101452d0d51c09bfe00b4adb13545a62766c713e58dbcee1
    experiment:
      kind: prbs
      duration: 2.0
      clock_period: 0.0001
      seed: 1
      levels_rule: peak stress of the simulated response <= 0.5 x yield strength
      offset: 0.01188181924893676
      amplitude: 0.01188181924893676
      peak_force: 0.02376363849787352
      peak_stress_ratio: 0.49759236234091314
      saturated_samples: 0
    sampling_period: 0.0001
    simulator: flexgripper.dynamics.Engine (2 of 70 modes integrated, static correction for the rest)
notes: []
