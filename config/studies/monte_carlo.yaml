# Robustness of the packaged tail's controller (tail-buffet study --spec monte_carlo.yaml
# --out DIR): 200 draws of the modal stiffness and damping and of the buffet's peak frequency,
# the controller designed at the base point kept at every draw.
study:
  description: Monte Carlo over stiffness, damping and buffet peak frequency, fixed controller
  base: null
  controller: fixed
  axes:
    stiffness_scale: {normal: [1.0, 0.05]}               # K = diag(omega^2) x s_K (Eq. 15)
    damping_scale: {uniform: [0.7, 1.3]}                 # C = a M + b K x s_C (Eq. 8)
    peak_frequency_parameter: {normal: [0.6, 0.06]}      # f_p = n V / c_ref
  samples: 200
  seed: 16
  spillover: true
  plots:
    histograms: [reduction_pct, max_3sigma_voltage, flutter_margin, saturation_fraction, gain_margin_db]
