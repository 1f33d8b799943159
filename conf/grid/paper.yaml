defaults:
  - grid_schema
  - _self_

# the paper's evaluation (SPEC 9): (feedback mode / controller preset) x fill ratio;
# 100 seeds of 3600 s each come from evaluate.yaml (n_seeds, sim.duration_s)
groups:
  - u-/empirical
  - u-/optimized_u_minus
  - u+/empirical
  - u+/optimized_u_plus
fill_ratios: [0.40, 0.48, 0.52, 0.60]
