site_name: jaxfric
site_description: Friction-induced vibration of the mass-on-a-belt oscillator, in JAX.
repo_name: jaxfric
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      toggle: {icon: material/brightness-4, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-7, name: Light mode}

# the gallery's own README and build script belong to the repository view, not the site
exclude_docs: |
  gallery/README.md
  gallery/build.py
  hooks.py

hooks:
  - docs/hooks.py

nav:
  - Getting started: index.md
  - Theory: theory.md
  - Examples: []          # filled in by docs/hooks.py, one page per examples/*.py
  - API reference: []     # filled in by docs/hooks.py from jaxfric/__init__.py
  - Command line: cli.md
  - Performance: performance.md
  - Changelog: changelog.md

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: null
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: false
            members_order: source
            filters: ["!^_", "^__init__$"]
            show_if_no_docstring: false
            heading_level: 2
