# The documentation site: `make docs` (mkdocs build --strict) writes site/.
site_name: toolreach
site_description: The ToolReach tool-use environment, the deep hybrid active-inference agent and its benchmark
docs_dir: docs
strict: true
# broken links and anchors fail the strict build
validation:
  links:
    anchors: warn
exclude_docs: |
  hooks/
theme:
  name: material
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Results: results.md
  - Gallery: gallery.md
  - How-to:
      - Plug in your own agent: own-agent.md
  - User guide:
      - Environment: environment.md
      - Benchmark: benchmark.md
      - Run report page: report.md
      - The agent: agent.md
      - Baselines: baselines.md
      - RL baselines (PPO, SAC): rl.md
      - Ray, sweeps and clusters: ray.md
      - Datasets and behaviour cloning: datasets.md
      - Resuming and safety: safety.md
  - Reference:
      - Command line: cli.md
      - Interfaces: interfaces.md
      - Code layout and development: layout.md
  - Changelog: changelog.md
hooks:
  - docs/hooks/generated.py
markdown_extensions:
  - tables
  - admonition
  - toc: {permalink: true}
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            show_if_no_docstring: false
            filters: ["!^_"]
            heading_level: 2
