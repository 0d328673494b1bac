site_name: ridechaos
site_description: Nonlinear vehicle ride dynamics, chaos diagnostics and delayed-feedback chaos control
repo_url: ""
docs_dir: docs
site_dir: site
strict: true
theme:
  name: readthedocs
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - "Tutorial: the paper's study": tutorial.md
  - How-to:
      - Simulate a car on a road: howto/simulate.md
      - Sweep the forcing frequency and find jumps: howto/sweep.md
      - Diagnose chaos: howto/chaos.md
      - Periodic orbits and continuation: howto/orbits.md
      - Two-parameter bifurcation curves: howto/curves.md
      - Basins of attraction and disturbance margins: howto/basins.md
      - Explore interactively: howto/explore.md
      - The car as an FMU (Simulink, OpenModelica, fmpy): howto/fmu.md
      - Control the chaos: howto/control.md
      - Stability and robustness of a controller: howto/robustness.md
      - Ride quality, comfort and road holding: howto/ride.md
      - Parameter maps, on a cluster: howto/maps.md
      - Reproduce the paper's report: howto/reproduce.md
      - Your own vehicle and road: howto/own-model.md
      - Extend ridechaos (systems, observers, controllers): howto/extend.md
  - Reference:
      - Command line: reference/cli.md
      - Python API: reference/api.md
  - Paper notes: paper-notes.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Architecture: architecture.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - toc:
      permalink: true
