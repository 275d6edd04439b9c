site_name: kgnav
site_description: Commonsense knowledge and embodied navigation on one graph substrate
repo_url: ""
docs_dir: docs
site_dir: build/site
strict: true
exclude_docs: |
  hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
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
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
validation:
  links:
    not_found: warn
    anchors: warn
nav:
  - Getting started: index.md
  - Guides:
      - Navigation graphs, scans and zones: guides/graphs.md
      - Running and scoring planners: guides/running.md
      - The agent contract: guides/contract.md
      - Batched rollouts and training: guides/training.md
      - Knowledge graphs: guides/knowledge.md
      - The sub-goal service: guides/service.md
      - Real data: guides/data.md
  - Systems:
      - AZHP: systems/azhp.md
      - SF-ODNav: systems/sfodnav.md
      - AKCR-AH: systems/akcr.md
      - HSPNav: systems/hspnav.md
      - "HSPNav: the record of runs": hspnav.md
  - Results:
      - Experiments: experiments/README.md
      - AZHP: experiments/azhp/README.md
      - SF-ODNav: experiments/sfodnav/README.md
      - AKCR-AH: experiments/akcr/README.md
      - HSPNav: experiments/hspnav/README.md
  - Benchmarks: benchmarks.md
  - API reference: reference/index.md
