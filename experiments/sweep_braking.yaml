# Braking level x rider mass with the lumped rider: 10 x 3 = 30 runs.
#
#   scooter-drake sweep experiments/sweep_braking.yaml --out sweep_braking.parquet [--workers 2 |
#       --local-cluster | --scheduler tcp://host:8786]
#
# Writes the table (run_id, braking_level, rider_mass_kg, metrics in SI units), the log of
# finished runs sweep_braking.parquet.runs.jsonl (a rerun finishes only the missing runs) and the
# figures sweep_braking_<metric>_vs_braking_level.png and sweep_braking_<metric>_heatmap.png.
# Each rider mass is one cruise (standstill and acceleration simulated once); its ten braking
# levels restart from it. The spec format is documented in scooter_drake/sweep/spec.py.

base:                              # simulation config fields (inline; or a path to a config YAML)
  model: {rider: lumped}
  # The paper's 10 s standstill and 15 s acceleration; 20 s of braking so that even S_b = 0.1
  # (about 0.4 m/s^2) comes to a stop.
  maneuver: {standstill_s: 10.0, throttle_ramp_s: 5.0, acceleration_s: 15.0, braking_s: 20.0}

design: grid
parameters:
  - {name: braking_level, linspace: [0.1, 1.0, 10]}      # maneuver.braking_level, S_b [-]
  - {name: rider_mass_kg, values: [60.0, 76.0, 95.0]}    # lumped rider mass (scaled model file)

metrics: [initial_speed_mps, stopped, stopping_time_s, stopping_distance_m, mean_decel_mps2,
          mfdd_mps2, peak_decel_mps2, front_lock_total_s, rear_lock_total_s, passes_min_decel]
plots: [stopping_distance_m, mfdd_mps2]
