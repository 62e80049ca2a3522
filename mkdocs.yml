site_name: dlcc
site_description: The maximum allowable load of wheeled mobile manipulators along a given trajectory
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py

nav:
  - Home: index.md
  - User guide:
      - What dlcc computes: method.md
      - The Python API: python.md
      - Config files: config.md
      - Tip-over and traction: support.md
      - Guaranteed over tolerances: guaranteed.md
      - URDF arms: urdf.md
      - Robots by name: robots.md
      - Joint trajectories: trajectories.md
      - Payload maps: maps.md
      - Optimising the resolution: optimize.md
      - Optimising the time law: timelaw.md
      - Design studies: studies.md
      - Generated C: codegen.md
      - Commands: commands.md
      - Speed: speed.md
      - Examples: examples/README.md
  - results.json: results.md
  - API reference: api.md
  - Reports:
      - The paper's cases: reports/paper.md
      - The optimiser: reports/optim.md
      - URDF robots: reports/robots.md
      - Speed: reports/bench.md
      - The first run: reports/cold.md
      - A design study's speed: reports/study_bench.md
      - The time law: reports/pareto.md
  - Design notes: design.md

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_bases: false
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            show_if_no_docstring: false
            filters: ["!^_"]
            heading_level: 3

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
