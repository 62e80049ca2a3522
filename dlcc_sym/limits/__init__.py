"""Stage 2, the limits: every limit as an object (motor band, no-load speed, tip-over, traction) that gives, from
the model's per-point symbolic quantities, the admissible load interval and its reason code, the NLP's rows and the
start bound's rows (`limits`). Built on the model; nothing here knows how a trajectory is evaluated.
"""

from . import registry  # noqa: F401  (numbers the limits' reason codes before any limit set is built)
