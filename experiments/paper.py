"""The method paper's figures that the experiments set ours beside (cited, not measured here).

Source: the Greenscapes method paper as summarised in ``../shared/METHODS.md`` and in the issue
"Validation: the method paper's experiments" (Table 1, Table 2, Fig. 12, Fig. 14 and the runtime
section of the paper).
"""

#: Table 1, total cost of the real park, the prior (μ, σ) and the optimised layout (μ, σ).
TABLE1_COST_REAL = 1.30
TABLE1_COST_PRIOR = (0.40, 0.10)
TABLE1_COST_OPTIMISED = (0.05, 0.01)
#: Table 2, the joint shade-and-biomass objective after refinement from the prior and from random.
TABLE2_PRIOR_CMA = 0.006
TABLE2_RANDOM_CMA = 0.12
#: Runtime on a laptop GPU: seconds per generation, minutes per 100 generations.
RUNTIME_GENERATION_S = 23.0
RUNTIME_100_MIN = 38.0
#: Table 1's number of independent priors.
TABLE1_RUNS = 30
