# Build the book with the README's command and publish _build/html on GitHub Pages.
# It runs on GitHub only (tests/test_publishing.py checks its structure here; it cannot run on the
# project's own machines). In the repository's settings, Pages must be set to "GitHub Actions".
name: book

on:
  push:
    branches: [main]
  workflow_dispatch:

permissions:
  contents: read
  pages: write
  id-token: write

# One deployment at a time; a newer push waits for the running one instead of cancelling it.
concurrency:
  group: pages
  cancel-in-progress: false

jobs:
  build:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - name: Check out the repository
        uses: actions/checkout@v4
      - name: Python 3.11 (the version the pins are for)
        uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Build the book
        run: make book
      - name: Open every page offline in a browser
        # The runner image ships Google Chrome; .ci/browser_check.py drives it like Chromium.
        run: .venv/bin/python .ci/browser_check.py _build/html --chromium "$(command -v google-chrome)"
      - name: Upload the site
        uses: actions/upload-pages-artifact@v3
        with:
          path: _build/html

  deploy:
    needs: build
    runs-on: ubuntu-latest
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - name: Deploy to GitHub Pages
        id: deployment
        uses: actions/deploy-pages@v4
