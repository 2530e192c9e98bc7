# The same pinned set as requirements.txt, for conda users:
#   conda env create -f environment/environment.yml && conda activate refrig && pip install -e .
# tests/test_environment.py checks that both files pin the same packages at the same versions.
name: refrig
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - numpy==2.3.5
      - scipy==1.17.1
      - pandas==3.1.2
      - matplotlib==3.11.2
      - control==0.10.2
      - casadi==3.8.2
      - CoolProp==8.0.0
      - jupyter-book==1.0.4.post1
      - jupytext==1.19.7
      - nbclient==0.11.0
      - nbval==0.11.0
      - pytest==9.2.0
      - tqdm==4.70.1
      - nfoursid==1.0.2
      - ipykernel==7.4.0
      - ruff==0.17.7
      - daqp==0.11.0
      - sphinx-mathjax-offline==0.0.2
      - playwright==1.66.0
      - optuna==5.1.0
      - cmaes==0.13.1
      - dask==2026.11.0
      - distributed==2026.11.0
      - hypothesis==6.170.15
      - gymnasium==1.4.0
      - build==1.6.1
      - check-wheel-contents==0.6.3
