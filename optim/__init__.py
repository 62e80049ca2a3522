"""optim: search the redundancy resolution that lets the robot carry the most.

The redundancy variables X_z(t) follow their family's straight line plus a smooth correction
(`dlcc_sym.model.correction.PathCorrection`); an
NLP over the correction's coefficients maximises m_load subject to every
counted limit (the motors' torque–speed bands, and with a support its tip-over edges and traction where counted) at
every grid point (epigraph form), solved by IPOPT with exact CasADi derivatives.
"""

from optim.nlp import OptimResult, OptimSettings, optimize

__all__ = ["OptimResult", "OptimSettings", "optimize"]
