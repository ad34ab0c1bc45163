# The documentation site: `make docs` builds it into site/ (offline, strict); open
# site/index.html. docs/_hooks.py adds the notebooks and benchmarks/ to the site and renders
# equations to MathML at build time.
site_name: smcjax
site_description: Sliding-mode controllers for nonlinear plants, simulated and tuned with JAX and diffrax.
docs_dir: docs
site_dir: site
# Pages are page.html, not page/index.html: links work with site/ opened from the disk.
use_directory_urls: false
strict: true
exclude_docs: |
  /_hooks.py
  /_griffe.py
  /_notebooks.py
  /_tank_leak_eso.py
hooks:
  - docs/_hooks.py

theme:
  name: material
  font: false  # no web fonts: the site is read offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
      # GitHub's anchors, which the committed report's table of contents uses.
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight:
      use_pygments: true
  - pymdownx.details

plugins:
  - search
  - mkdocs-jupyter:
      # The notebooks come executed: tests/test_notebooks.py runs each one and keeps the
      # copy, and docs/_hooks.py runs here only those whose copy is missing or stale.
      execute: false
      allow_errors: false
      include_requirejs: false
      include_source: false
      kernel_name: python3
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/_griffe.py:RedundantAliasesArePublic
              - docs/_griffe.py:EquinoxModulesAreDataclasses
              - docs/_griffe.py:SphinxRolesToReferences
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_if_no_docstring: true  # every public name is on its page
            show_root_full_path: true
            show_symbol_type_heading: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            # private names out; of the special ones, module hooks, validation and hashing out
            filters: ["!^_[^_]", "!^__(getattr|dir|check_init|post_init|hash)__$"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - The scenario schema: scenario.md
      - Output feedback: output-feedback.md
      - Command-line reference: cli.md
      - Metrics: metrics.md
      - Optimisers: optimisers.md
      - Refinement and robust tuning: refine-robust.md
      - Scaling over devices: scaling.md
      - Precision: precision.md
      - Extending smcjax: extending.md
      - Identification: identify.md
      - python-control: python-control.md
  - Derivations: derivations.md
  - Reproducing the thesis:
      - The cases: reproduction.md
      - The report: reproduction/report.md
  - Benchmarks: benchmarks/README.md
  - The tank bridge: tank-bridge.md
  - Notebooks:
      - Quick start: notebooks/01_quickstart.ipynb
      - MPSO tuning: notebooks/02_mpso_tuning.ipynb
      - Refinement and robustness: notebooks/03_refine_robust.ipynb
      - The tank bridge: notebooks/04_tank_bridge.ipynb
      - Bring your own plant: notebooks/05_bring_your_own_plant.ipynb
      - Identification: notebooks/06_identify.ipynb
      - Output feedback: notebooks/07_output_feedback.ipynb
  - API reference:
      - smcjax: api/smcjax.md
      - smcjax.plants: api/plants.md
      - smcjax.control: api/control.md
      - smcjax.sliding: api/sliding.md
      - smcjax.signals: api/signals.md
      - smcjax.estimators: api/estimators.md
      - smcjax.optim: api/optim.md
      - smcjax.bridge: api/bridge.md
