# Jupyter Book 1 configuration (jupyter-book>=1.0.4,<2).
# Build: jupyter-book build . -W -n --keep-going   (or `make book`)
title: "refrig: MPC with a conditional integral on a re-created PID2018 refrigeration benchmark"
author: the refrig project
copyright: "2026"

only_build_toc_files: true
exclude_patterns:
  - .venv
  - .venv/**
  - _build
  - .nbval
  - .git
  - .ci
  - .pytest_cache
  - .ruff_cache
  - "**/.ipynb_checkpoints"
  - README.md
  - tests
  - environment
  - refrig
  - data
  - bench
  - "*.egg-info"
  - .github
  - .binder
  - book/_ext

execute:
  # Executed notebooks are cached in _build/.jupyter_cache; a chapter re-runs when its code changes.
  execute_notebooks: cache
  # The longest cell (a full closed-loop run) must finish within this many seconds.
  timeout: 600
  # A cell that raises is an error of the build, not a page with a traceback on it.
  allow_errors: false

parse:
  myst_enable_extensions:
    - amsmath
    - colon_fence
    - deflist
    - dollarmath
    - smartquotes
    - substitution

bibtex_bibfiles:
  - references.bib

# The repository's address, set once here: the repository button, the Binder launch button and
# the links from each chapter to its source are made from it. Change `url` when the repository
# moves (a test checks it is a GitHub address, which the Binder button needs).
repository:
  url: https://github.com/refrig-project/refrig
  branch: main
  path_to_book: ""

html:
  use_issues_button: false
  use_repository_button: true
  # Each chapter's download menu offers its source (.md, a MyST notebook) and, because a launch
  # service is configured below, the executed notebook (.ipynb).
  use_download_button: true
  home_page_in_navbar: true

# The launch button opens the chapter as a notebook on Binder, built from .binder/.
launch_buttons:
  notebook_interface: jupyterlab
  binderhub_url: https://mybinder.org

sphinx:
  extra_extensions:
    # MathJax 3 shipped with the package and copied into _build/html/_static/mathjax, so the
    # formulas render from file:// and without network (Sphinx would load MathJax from a CDN).
    - sphinx-mathjax-offline
  local_extensions:
    # book/_ext/page_scripts.py: each inline script once per page (see its docstring).
    page_scripts: book/_ext
  config:
    # pydata-sphinx-theme reads the colour mode from here; unset, it logs a console error.
    html_context:
      default_mode: auto
    bibtex_reference_style: author_year
    bibtex_default_style: plain
    html_show_copyright: false
