site_name: robustrel
site_description: Reliability-based robustness of controlled structures (after Spencer et al., 1994)
docs_dir: docs
site_dir: build/site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

hooks:
  - docs/hooks.py

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            show_signature_annotations: false

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

exclude_docs: |
  requirements.txt
  hooks.py

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to guides:
      - Pose a problem in a file: how-to/problem-file.md
      - Pose your own structure: structures.md
      - Choose a back-end: how-to/choose-backend.md
      - Compare back-ends: how-to/compare.md
      - Write and register a back-end: plugins.md
      - Use the pytest fixture: how-to/pytest-fixture.md
      - Read the report: how-to/read-report.md
  - Explanation:
      - The limit states: explanation/limit-states.md
      - Stability, modes and series systems: explanation/stability.md
      - Several design points: explanation/design-points.md
      - When FORM is not enough: explanation/form-sorm.md
      - Status, checks and agreement: explanation/agreement.md
      - Architecture and design log: architecture.md
  - Reference:
      - API: reference/api.md
      - Problem-file schema: problem-files.md
      - Command line: reference/cli.md
      - Examples: examples.md
      - Performance: performance.md
  - Reproducing the paper: reproducing-the-paper.md
