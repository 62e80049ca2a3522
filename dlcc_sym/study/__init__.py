"""Design studies: many evaluations of one config with some keys replaced.

`keys` reads and replaces numeric config keys (``arm.links[1].length``), `designs` builds grids, lists and Latin
hypercube samples of them, `run` evaluates the designs (one process, a process pool or a Dask cluster) into a
resumable CSV, `search` finds the value of one key at which the robot carries a given load (`dlcc fastest`,
`dlcc solve`), `plots` draws the results and `cli` registers `dlcc sweep`, `dlcc fastest` and `dlcc solve`.
"""
