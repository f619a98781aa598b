site_name: catmdp
site_description: The category of MDPs, computable (after "Reduce, Reuse, Recycle")
repo_url: ""
docs_dir: docs
theme:
  name: material
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Theorem 3: theorem3.md
  - Errata to the paper: paper_errata.md
  - Reduce, reuse, recycle: reduce_reuse_recycle.md
  - Exact mode: exact.md
  - Performance: performance.md
  - robosuite: robosuite.md
  - robosuite study: robosuite_study.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            docstring_style: sphinx
            show_root_heading: true
            members_order: source
markdown_extensions:
  - tables
  - admonition
  - pymdownx.superfences
