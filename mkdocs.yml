site_name: psmkit
site_description: Phase Space Models with inverse optimal control — learn robot motions from demonstrations and grade new executions
docs_dir: docs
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
  - Python API: api.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
