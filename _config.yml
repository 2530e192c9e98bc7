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
  # Executed notebooks are cached in _build/.jupyter_cache; a chapter re-runs when its code changes
  # (and `make book` drops the cache when refrig/ or data/ changed: see the Makefile).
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
    # The API reference (book/api.md) from the docstrings: autodoc, autosummary tables, and
    # NumPy-style sections through napoleon (book/_ext/api_docstrings.py tunes it).
    - sphinx.ext.autodoc
    - sphinx.ext.autosummary
    - sphinx.ext.napoleon
  local_extensions:
    # book/_ext/page_scripts.py: each inline script once per page (see its docstring).
    page_scripts: book/_ext
    # book/_ext/api_docstrings.py: napoleon for functions and classes, not for the prose doc
    # comments of data, attributes and properties (see its docstring).
    api_docstrings: book/_ext
  config:
    # API reference. The signatures leave out the annotations: the docstrings give each type
    # in NumPy style (with shapes and units), and an annotation such as np.ndarray could not be
    # linked anyway (no intersphinx: the build is offline). Members in the order of the source.
    autodoc_typehints: none
    autodoc_member_order: bysource
    # Defaults as written in the source (PLANT_PARAMETERS_FILE), not as evaluated: a path under
    # the repository would print the folder of the clone that built the book.
    autodoc_preserve_defaults: true
    napoleon_google_docstring: false
    napoleon_numpy_docstring: true
    # An "Attributes" section becomes :ivar: fields: the dataclass fields that autodoc documents
    # as attributes would otherwise be described twice.
    napoleon_use_ivar: true
    # Under -n every word of a parameter's type is looked up as a class. These are not classes
    # of this project, and with the build offline (no intersphinx) cannot be linked:
    nitpick_ignore_regex:
      # NumPy-docstring type words and shape or dimension names, all lower case ("array_like",
      # "optional", "sequence of", "callable", "(n_samples, 2)"): the project's classes are
      # CamelCase
      - [py:class, '[a-z_][a-z0-9_ ]*']
      # shapes' numbers and one- or two-letter matrix names: "array (n, 2)", "Ad", "K_x"
      - [py:class, '\d+|\d+ \w+|[A-Z][a-z]?(_[A-Za-z]+)?']
      # the members of a value set, "{'zoh', 'foh'}"; "dict of str to X" (Sphinx splits a type
      # at "of" but not at "to"); "PlantSimulator-like" (duck typing)
      - [py:class, '[{''"].*|.*[''"}]|str to .*|.*-like']
      # other packages' types, in full or short: numpy, pandas, pathlib, matplotlib, SciPy,
      # Optuna, CasADi, concurrent.futures
      - [py:class, 'ndarray|DataFrame|Series|Path|Figure|Axes|Executor']
      - ['py:(class|func|meth|obj|data|mod)',
         '(numpy|pandas|pathlib|concurrent|matplotlib|scipy|optuna|casadi)(\.| ).*']
    # pydata-sphinx-theme reads the colour mode from here; unset, it logs a console error.
    html_context:
      default_mode: auto
    bibtex_reference_style: author_year
    bibtex_default_style: plain
    html_show_copyright: false
