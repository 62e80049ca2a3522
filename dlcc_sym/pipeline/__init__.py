"""Stage 5, the pipeline: resolve the motion and reduce the capacity.

`trajectory` (the task and the start configuration), `evaluate` (`evaluate`, `evaluate_many`, `Case` beside
`Result`), `capacity` (m_load, the limiting column and point), `lazy` (fields computed on first read).
"""
