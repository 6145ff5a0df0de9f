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
  api_reference.py

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to guides:
      - Pose a problem in a file: how-to/problem-file.md
      - Pose your own structure: structures.md
      - Choose a back-end: how-to/choose-backend.md
      - Compare back-ends: how-to/compare.md
      - Run on several workers: how-to/run-at-scale.md
      - Write and register a back-end: plugins.md
      - Use the pytest fixture: how-to/pytest-fixture.md
      - Read the report: how-to/read-report.md
  - Explanation:
      - The limit states: explanation/limit-states.md
      - Stability, modes and series systems: explanation/stability.md
      - Several design points: explanation/design-points.md
      - When FORM is not enough: explanation/form-sorm.md
      - Status, checks and agreement: explanation/agreement.md
      - The check sample and its power: explanation/answer-checks.md
      - Architecture: architecture.md
      - Design decisions:
          - decisions/index.md
          - decisions/0001-limit-states-are-values.md
          - decisions/0002-one-namespace-for-plugins.md
          - decisions/0003-mode-clusters-and-eigenvalue-continuation.md
          - decisions/0004-form-over-series-components.md
          - decisions/0005-which-components-are-pursued.md
          - decisions/0006-sorm-exact-paraboloid.md
          - decisions/0007-rms-limit-states-in-logarithms.md
          - decisions/0008-exact-sensitivities.md
          - decisions/0009-batched-kernels.md
          - decisions/0010-library-calls-over-hand-made-speed.md
          - decisions/0011-series-system-integral.md
          - decisions/0012-one-general-structure-model.md
          - decisions/0013-samples-outside-the-physical-domain.md
          - decisions/0014-every-answer-is-checked.md
          - decisions/0015-far-tails-in-logarithms.md
          - decisions/0016-options-validated-at-construction.md
          - decisions/0017-plugin-loading.md
          - decisions/0018-comparisons-in-worker-processes.md
          - decisions/0019-capabilities-and-comparisons.md
          - decisions/0020-html-report-data-template-inline-svg.md
          - decisions/0021-several-design-points-of-one-function.md
          - decisions/0022-folders-and-layers-held-by-import-linter.md
          - decisions/0023-rms-limit-states-carry-their-instability.md
          - decisions/0024-chunked-sampling-on-any-executor.md
  - Reference:
      - API: reference/api.md
      - Problem-file schema: problem-files.md
      - Command line: reference/cli.md
      - Examples: examples.md
      - Performance: performance.md
  - Reproducing the paper: reproducing-the-paper.md
