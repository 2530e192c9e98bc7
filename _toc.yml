# Table of contents (Jupyter Book 1). Only files listed here are built and tested.
# Chapters are MyST Markdown notebooks with a jupytext header; `make test` executes each through
# nbval. Add a chapter by adding its file under the right part.
format: jb-book
root: book/intro
parts:
  - caption: The study
    chapters:
      - file: book/plant
      - file: book/benchmark
      - file: book/identification
      - file: book/mpc
      - file: book/conditional_integral
      - file: book/results
      - file: book/tuning
      - file: book/optimized_tuning
      - file: book/beyond
      - file: book/noise_mismatch
      - file: book/conclusions
  - caption: Using refrig
    chapters:
      - file: book/own_controller
  - caption: Appendix
    chapters:
      - file: book/z_performance
      - file: book/z_reproducibility
      - file: book/api
  - caption: Back matter
    chapters:
      - file: book/references
