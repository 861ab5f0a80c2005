site_name: beesight
site_description: Bee-inspired optical-flow and fuzzy obstacle avoidance for quadcopters, with its SITL
repo_url: https://github.com/beesight/beesight
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Overview: index.md
  - Quick start: quickstart.md
  - The method:
      - Vision: vision.md
      - Control, the frontal stage and the map: control.md
  - The companion: companion.md
  - Seeing a flight: seeing.md
  - The SITL and its worlds: sitl.md
  - Real firmware in the loop: firmware.md
  - Running on a board: board.md
  - Reliability: reliability.md
  - Configuration: configuration.md
  - Benchmarks: benchmarks.md
  - Architecture: architecture.md
  - API reference: reference.md
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [build/docs-src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
