"""Stage 5, the pipeline: resolve the motion and reduce the capacity.

`start_pose` (the start configuration that puts the robot on the task), `evaluate` (`evaluate`, `evaluate_many`,
`Case` beside `Result`, `Result.positions`), `capacity` (m_load, the limiting column and point), `lazy` (fields
computed on first read).
"""
