"""Stage 3, the per-point chain: `model.Structure` and `model.Model` string the model and the limits into named
CasADi Functions (kinematics, rates, dynamics, reference, integrator step, the whole trajectory), the one definition
that the evaluator, the compiled path, the optimiser and the start bound consume.
"""
