site_name: psmkit
site_description: Phase Space Models with inverse optimal control — learn robot motions from demonstrations and grade new executions
docs_dir: docs
# Build with `mkdocs build --strict` (the docs extra: pip install -e ".[docs]");
# the output goes to site/, which is not committed.
# Scripts in docs/ (the figure script, the build's griffe extension) are not pages.
exclude_docs: |
  *.py
  __pycache__/
# Broken links and anchors are warnings, so --strict fails on them.
validation:
  links:
    anchors: warn
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Bring your own data: data.md
  - Concepts and maths: concepts.md
  - The Phase Space Model: psm.md
  - Grading executions: evaluation.md
  - Robots and limits: robots.md
  - Command line and configs: cli.md
  - Sweeps and clusters: sweeps.md
  - Writing a plugin: plugins.md
  - Reliability and security: reliability.md
  - Python API guide: api.md
  - API reference:
      - reference/index.md
      - Built-in plugins: reference/plugins.md
      - Core modules:
          - psmkit.api: reference/api.md
          - psmkit.demonstration: reference/demonstration.md
          - psmkit.interfaces: reference/interfaces.md
          - psmkit.registry: reference/registry.md
          - psmkit.hookspecs: reference/hookspecs.md
          - psmkit.errors: reference/errors.md
          - psmkit.phase: reference/phase.md
          - psmkit.smoothing: reference/smoothing.md
          - psmkit.objectives: reference/objectives.md
          - psmkit.convex: reference/convex.md
          - psmkit.feedback: reference/feedback.md
          - psmkit.streaming: reference/streaming.md
          - psmkit.metrics: reference/metrics.md
          - psmkit.model_io: reference/model_io.md
          - psmkit.preprocessing: reference/preprocessing.md
          - psmkit.kinematics: reference/kinematics.md
          - psmkit.runconfig: reference/runconfig.md
          - psmkit.job: reference/job.md
          - psmkit.experiments: reference/experiments.md
          - psmkit.results: reference/results.md
          - psmkit.report: reference/report.md
          - psmkit.html_report: reference/html_report.md
          - psmkit.figures: reference/figures.md
          - psmkit.cli: reference/cli.md
          - psmkit.testing: reference/testing.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            # Roles such as :class:`X`, `#:` attribute comments and prose after a
            # parameter list, as psmkit's docstrings write them (docs/ext/sphinx_compat.py).
            extensions:
              - docs/ext/sphinx_compat.py:SphinxCompat:
                  # Every module that has a reference page: only objects in these
                  # become links (add a module here when its page is added).
                  modules:
                    - psmkit
                    - psmkit.api
                    - psmkit.cli
                    - psmkit.convex
                    - psmkit.demonstration
                    - psmkit.errors
                    - psmkit.experiments
                    - psmkit.feedback
                    - psmkit.streaming
                    - psmkit.figures
                    - psmkit.hookspecs
                    - psmkit.interfaces
                    - psmkit.kinematics
                    - psmkit.metrics
                    - psmkit.model_io
                    - psmkit.objectives
                    - psmkit.phase
                    - psmkit.preprocessing
                    - psmkit.registry
                    - psmkit.runconfig
                    - psmkit.smoothing
                    - psmkit.job
                    - psmkit.results
                    - psmkit.report
                    - psmkit.testing
                    - psmkit_pytest
                    - psmkit.html_report
                    - psmkit_plugins.dmp
                    - psmkit_plugins.gmm
                    - psmkit_plugins.dtw
                    - psmkit_plugins.synthetic
                    - psmkit_plugins.dataset_files
                    - psmkit_plugins.dataset_uiprmd
                    - psmkit_plugins.dataset_c3d
                    - psmkit_plugins.robot_limits
                    - psmkit_plugins.robot_model
                    - psmkit_plugins.phase_velocity
                    - psmkit_plugins.table1
                    - psmkit_plugins.learners
                    - psmkit_plugins.learners_ioc
                    - psmkit_plugins.grading_families
                    - psmkit_plugins.psm
                    - psmkit_plugins.psm.space
                    - psmkit_plugins.psm.expert
                    - psmkit_plugins.psm.model
                    - psmkit_plugins.psm.rows
                    - psmkit_plugins.psm.plan
                    - psmkit_plugins.psm.controller
                    - psmkit_plugins.psm.weights
                    - psmkit_plugins.psm.fastqp
                    - psmkit_plugins.psm.penalty
                    - psmkit_plugins.psm.streaming
            # Load the core first, so that plugin docstrings can link to it.
            preload_modules: [psmkit]
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_source: true
markdown_extensions:
  - admonition
  - def_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
