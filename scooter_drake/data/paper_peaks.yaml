# Peak angular velocities of the rider's segments during braking, as printed in the text of
# section 4 ("Results and discussion") of
#   A. D. Vella, E. Digo, A. Vigliani, "Modeling, simulation, and validation of E-scooter braking
#   dynamics using multibody methods", Multibody Syst Dyn 66 (2026) 783-808.
# The paper gives no time series in tabular form; these summary values are the only numbers of
# the rider response it reports. Signals follow the shared DataFrame column names (SI units):
#   gyro_trunk_y_radps  trunk omega_y  (Fig. 8a, 10a, 17a); positive = backward rotation
#   gyro_thigh_z_radps  thigh omega_z  (Fig. 8b, 10b, 17b)
#   gyro_shank_z_radps  shank omega_z  (Fig. 8c, 10c, 17c)
# statistic "max" is the positive peak (u of Eq. 6), "min" the negative peak (v of Eq. 7).
# The paper reads the peaks off plots of the first seconds of braking; it does not state the
# window, nor any spread over the 3 repetitions per level, so "uncertainty" is null. Values are
# rounded to 0.01 rad/s (0.1 rad/s for the heavy-braking trunk, "approximately -0.2").
#
# Two target sets:
#   measured     the experimental peaks (the targets)
#   paper_model  the paper's own tuned Simscape model, same 18 quantities (a reference score:
#                scored against `measured` with Eq. 5's u and v terms it gives 4.57 in total,
#                1.50 heavy, 1.30 medium, 1.78 light)
schema_version: 1
reference: "Vella, Digo, Vigliani, Multibody Syst Dyn 66 (2026) 783-808, section 4"
units: SI (rad/s for angular velocities, s for times)
target_sets:
  measured:
    description: Experimental peak angular velocities (Opal MIMUs, 20 Hz low-pass), section 4.
    targets:
      # ---- heavy braking (S_b = 1), Fig. 8 -------------------------------------------------
      - {name: heavy_trunk_wy_max, signal: gyro_trunk_y_radps, level: heavy, statistic: max,
         value: 0.80, uncertainty: null,
         source: "Sec. 4, Fig. 8a: trunk positive peak 0.8 rad/s (experimental)"}
      - {name: heavy_trunk_wy_min, signal: gyro_trunk_y_radps, level: heavy, statistic: min,
         value: -0.20, uncertainty: null,
         source: "Sec. 4, Fig. 8a: trunk negative peak approximately -0.2 rad/s (both)"}
      - {name: heavy_thigh_wz_min, signal: gyro_thigh_z_radps, level: heavy, statistic: min,
         value: -0.35, uncertainty: null,
         source: "Sec. 4, Fig. 8b: thigh negative peak -0.35 rad/s (experimental)"}
      - {name: heavy_thigh_wz_max, signal: gyro_thigh_z_radps, level: heavy, statistic: max,
         value: 0.32, uncertainty: null,
         source: "Sec. 4, Fig. 8b: thigh positive peak 0.32 rad/s (experimental)"}
      - {name: heavy_shank_wz_min, signal: gyro_shank_z_radps, level: heavy, statistic: min,
         value: -0.44, uncertainty: null,
         source: "Sec. 4, Fig. 8c: shank negative peak -0.44 rad/s (experimental)"}
      - {name: heavy_shank_wz_max, signal: gyro_shank_z_radps, level: heavy, statistic: max,
         value: 0.23, uncertainty: null,
         source: "Sec. 4, Fig. 8c: shank positive peak 0.23 rad/s (both)"}
      # ---- medium braking (S_b = 0.5), Fig. 10 ---------------------------------------------
      - {name: medium_trunk_wy_max, signal: gyro_trunk_y_radps, level: medium, statistic: max,
         value: 0.47, uncertainty: null,
         source: "Sec. 4, Fig. 10a: trunk positive peak 0.47 rad/s (experimental)"}
      - {name: medium_trunk_wy_min, signal: gyro_trunk_y_radps, level: medium, statistic: min,
         value: -0.11, uncertainty: null,
         source: "Sec. 4, Fig. 10a: trunk negative peak -0.11 rad/s (both)"}
      - {name: medium_thigh_wz_min, signal: gyro_thigh_z_radps, level: medium, statistic: min,
         value: -0.36, uncertainty: null,
         source: "Sec. 4, Fig. 10b: thigh negative peak -0.36 rad/s (experimental)"}
      - {name: medium_thigh_wz_max, signal: gyro_thigh_z_radps, level: medium, statistic: max,
         value: 0.19, uncertainty: null,
         source: "Sec. 4, Fig. 10b: thigh positive peak 0.19 rad/s (experimental)"}
      - {name: medium_shank_wz_min, signal: gyro_shank_z_radps, level: medium, statistic: min,
         value: -0.34, uncertainty: null,
         source: "Sec. 4, Fig. 10c: shank negative peak -0.34 rad/s (experimental)"}
      - {name: medium_shank_wz_max, signal: gyro_shank_z_radps, level: medium, statistic: max,
         value: 0.15, uncertainty: null,
         source: "Sec. 4, Fig. 10c: shank positive peak 0.15 rad/s (experimental)"}
      # ---- light braking (S_b = 0.2), Fig. 17 (Appendix D) ---------------------------------
      - {name: light_trunk_wy_max, signal: gyro_trunk_y_radps, level: light, statistic: max,
         value: 0.24, uncertainty: null,
         source: "Sec. 4, Fig. 17a: trunk positive peak 0.24 rad/s (experimental)"}
      - {name: light_trunk_wy_min, signal: gyro_trunk_y_radps, level: light, statistic: min,
         value: -0.07, uncertainty: null,
         source: "Sec. 4, Fig. 17a: trunk negative peak -0.07 rad/s (both)"}
      - {name: light_thigh_wz_min, signal: gyro_thigh_z_radps, level: light, statistic: min,
         value: -0.27, uncertainty: null,
         source: "Sec. 4, Fig. 17b: thigh negative peak -0.27 rad/s (experimental)"}
      - {name: light_thigh_wz_max, signal: gyro_thigh_z_radps, level: light, statistic: max,
         value: 0.14, uncertainty: null,
         source: "Sec. 4, Fig. 17b: thigh positive peak 0.14 rad/s (experimental)"}
      - {name: light_shank_wz_min, signal: gyro_shank_z_radps, level: light, statistic: min,
         value: -0.24, uncertainty: null,
         source: "Sec. 4, Fig. 17c: shank negative peak -0.24 rad/s (experimental)"}
      - {name: light_shank_wz_max, signal: gyro_shank_z_radps, level: light, statistic: max,
         value: 0.08, uncertainty: null,
         source: "Sec. 4, Fig. 17c: shank positive peak 0.08 rad/s (experimental)"}
  paper_model:
    description: >-
      Peaks of the paper's own tuned Simscape multibody model ("numerical signal"), section 4.
      A reference prediction, not a target.
    targets:
      # ---- heavy braking ---------------------------------------------------------------------
      - {name: heavy_trunk_wy_max, signal: gyro_trunk_y_radps, level: heavy, statistic: max,
         value: 0.33, uncertainty: null,
         source: "Sec. 4, Fig. 8a: trunk positive peak 0.33 rad/s (numerical)"}
      - {name: heavy_trunk_wy_min, signal: gyro_trunk_y_radps, level: heavy, statistic: min,
         value: -0.20, uncertainty: null,
         source: "Sec. 4, Fig. 8a: trunk negative peak approximately -0.2 rad/s (both)"}
      - {name: heavy_thigh_wz_min, signal: gyro_thigh_z_radps, level: heavy, statistic: min,
         value: -0.53, uncertainty: null,
         source: "Sec. 4, Fig. 8b: thigh negative peak -0.53 rad/s (numerical)"}
      - {name: heavy_thigh_wz_max, signal: gyro_thigh_z_radps, level: heavy, statistic: max,
         value: 0.23, uncertainty: null,
         source: "Sec. 4, Fig. 8b: thigh positive peak 0.23 rad/s (numerical)"}
      - {name: heavy_shank_wz_min, signal: gyro_shank_z_radps, level: heavy, statistic: min,
         value: -0.50, uncertainty: null,
         source: "Sec. 4, Fig. 8c: shank negative peak -0.50 rad/s (numerical)"}
      - {name: heavy_shank_wz_max, signal: gyro_shank_z_radps, level: heavy, statistic: max,
         value: 0.23, uncertainty: null,
         source: "Sec. 4, Fig. 8c: shank positive peak 0.23 rad/s (both)"}
      # ---- medium braking --------------------------------------------------------------------
      - {name: medium_trunk_wy_max, signal: gyro_trunk_y_radps, level: medium, statistic: max,
         value: 0.22, uncertainty: null,
         source: "Sec. 4, Fig. 10a: trunk positive peak 0.22 rad/s (numerical)"}
      - {name: medium_trunk_wy_min, signal: gyro_trunk_y_radps, level: medium, statistic: min,
         value: -0.11, uncertainty: null,
         source: "Sec. 4, Fig. 10a: trunk negative peak -0.11 rad/s (both)"}
      - {name: medium_thigh_wz_min, signal: gyro_thigh_z_radps, level: medium, statistic: min,
         value: -0.27, uncertainty: null,
         source: "Sec. 4, Fig. 10b: thigh negative peak -0.27 rad/s (numerical)"}
      - {name: medium_thigh_wz_max, signal: gyro_thigh_z_radps, level: medium, statistic: max,
         value: 0.12, uncertainty: null,
         source: "Sec. 4, Fig. 10b: thigh positive peak 0.12 rad/s (numerical)"}
      - {name: medium_shank_wz_min, signal: gyro_shank_z_radps, level: medium, statistic: min,
         value: -0.26, uncertainty: null,
         source: "Sec. 4, Fig. 10c: shank negative peak -0.26 rad/s (numerical)"}
      - {name: medium_shank_wz_max, signal: gyro_shank_z_radps, level: medium, statistic: max,
         value: 0.12, uncertainty: null,
         source: "Sec. 4, Fig. 10c: shank positive peak 0.12 rad/s (numerical)"}
      # ---- light braking ---------------------------------------------------------------------
      - {name: light_trunk_wy_max, signal: gyro_trunk_y_radps, level: light, statistic: max,
         value: 0.14, uncertainty: null,
         source: "Sec. 4, Fig. 17a: trunk positive peak 0.14 rad/s (numerical)"}
      - {name: light_trunk_wy_min, signal: gyro_trunk_y_radps, level: light, statistic: min,
         value: -0.07, uncertainty: null,
         source: "Sec. 4, Fig. 17a: trunk negative peak -0.07 rad/s (both)"}
      - {name: light_thigh_wz_min, signal: gyro_thigh_z_radps, level: light, statistic: min,
         value: -0.15, uncertainty: null,
         source: "Sec. 4, Fig. 17b: thigh negative peak -0.15 rad/s (numerical)"}
      - {name: light_thigh_wz_max, signal: gyro_thigh_z_radps, level: light, statistic: max,
         value: 0.05, uncertainty: null,
         source: "Sec. 4, Fig. 17b: thigh positive peak 0.05 rad/s (numerical)"}
      - {name: light_shank_wz_min, signal: gyro_shank_z_radps, level: light, statistic: min,
         value: -0.14, uncertainty: null,
         source: "Sec. 4, Fig. 17c: shank negative peak -0.14 rad/s (numerical)"}
      - {name: light_shank_wz_max, signal: gyro_shank_z_radps, level: light, statistic: max,
         value: 0.04, uncertainty: null,
         source: "Sec. 4, Fig. 17c: shank positive peak 0.04 rad/s (numerical)"}
