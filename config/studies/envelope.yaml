# Flight envelope of the packaged tail (tail-buffet study --spec envelope.yaml --out DIR):
# a 5 x 5 grid over airspeed and buffet intensity through the base point (50 m/s, cp_rms 0.1),
# every point flown with the controller designed at the base point.
study:
  description: airspeed x buffet intensity around the base point, fixed controller
  base: null                 # null: the --config tail (default: the packaged one)
  controller: fixed
  axes:
    airspeed: {values: [40.0, 45.0, 50.0, 55.0, 60.0]}          # m/s
    cp_rms: {values: [0.05, 0.075, 0.1, 0.125, 0.15]}          # rms cp of the buffet
  spillover: true
  plots:
    heatmap_axes: [airspeed, cp_rms]
