"""Independent implementations the tests and `dlcc bench` check the pipeline against: `numpy_pipeline` (the whole
pipeline in numpy, written from the paper) and `pinocchio_ref` (the arm's torques by Pinocchio). Nothing in the
pipeline imports them.
"""
