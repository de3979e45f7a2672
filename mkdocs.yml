# The documentation site: `mkdocs serve` to browse it, `mkdocs build --strict` to check it
# (tests/test_docs.py does the latter). docs/hooks/site.py generates the measured-results pages
# from results/, leaves out the nav entries of optional pages that are not there, and turns
# the docstrings' Sphinx roles into plain code.
site_name: ik-testbed
site_description: >-
  A comparative inverse-kinematics testbed: closed-form arm-angle IK for S-R-S 7-DoF arms
  beside numerical and analytical peers, every answer verified by the harness.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    primary: indigo

hooks:
  - docs/hooks/site.py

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
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            show_attribute_values: false

exclude_docs: |
  hooks/

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - The arm angle: concepts/arm-angle.md
      - Feasible arm angles: concepts/feasible-sets.md
      - Continuity modes: continuity.md
      - Conventions: concepts/conventions.md
  - User guide:
      - Experiment configs: configs.md
      - Runs: runs.md
      - Reports: guide/reports.md
      - Compare and verify: guide/compare-verify.md
      - Notebooks: guide/notebooks.md
      - Dask and clusters: guide/clusters.md
      - Robots and URDF files: guide/robots.md
      - Solvers: guide/solvers.md
      - Input contract and errors: guide/errors.md
      - Simulation and bags: guide/simulation.md
      - Viewer: guide/viewer.md
      - ROS 2: ros.md
      - Plugins: plugins.md
  - Measured results:
      - results/index.md
      - Performance: performance.md
      - Malformed URDF files: urdf_errors.md
      - Malformed configs and calls: cli_errors.md
  - Developer guide: developers.md
  - API reference:
      - reference/index.md
      - testbed: reference/testbed.md
      - Results and the trial schema: reference/results.md
      - Columns: reference/columns.md
      - Reports and figures: reference/report.md
      - Solvers: reference/solvers.md
      - arm_angle: reference/arm-angle.md
      - Task kinds: reference/tasks.md
