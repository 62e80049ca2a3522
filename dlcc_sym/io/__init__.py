"""Stage 6, input and output: `config` (TOML configs, docs/config.md), `expression` (safe expressions in configs),
`presets` and `data/` (the paper's cases), `report` (tables and results.json), `paper_report` (reports/paper.md).
"""
