# The documentation site: `make docs` (mkdocs build --strict into site/), also built by
# tests/test_docs.py, so `make test` and CI fail on a broken link, a missing anchor or an
# API reference that does not resolve.
site_name: sphles
site_description: Meshless Lagrangian LES (WCMFM and delta+-SPH) and what it has found
docs_dir: docs
site_dir: site
strict: true
theme:
  name: readthedocs
  navigation_depth: 3
nav:
  - Home: index.md
  - Findings: findings.md
  - SFS models built for SPH: sfs_models.md
  - Using sphles:
      - Running sphles: running.md
      - Configuration: configuration.md
      - Studies and reports: studies.md
      - Diagnostics: diagnostics.md
      - Figures: figures/README.md
      - MPI runs: parallel.md
  - The method:
      - What sphles implements: method.md
      - Scheme, passes, backends: backends.md
      - Extending sphles: extending.md
      - API reference: api.md
  - Performance:
      - Performance: performance.md
      - Scaling across ranks: scaling.md
  - Notebook:
      - Contents: notebook/index.md
      - The paper's case at small N: notebook/paper.md
      - WCMFM against GIZMO: notebook/gizmo.md
      - GIZMO parity, pass by pass: gizmo_parity.md
      - Numerical dissipation, low Mach: notebook/low_mach.md
      - Noise mitigation: notebook/noise_mitigation.md
      - δ+-SPH beside WCMFM: notebook/delta_plus.md
      - Planar (2-D) runs: notebook/planar.md
      - Old page results.md: results.md
      - Old page noise_mitigation.md: noise_mitigation.md
# Broken links and anchors are errors under strict; a page missing from the nav is only
# reported (a new page builds before it is added to the nav).
validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
exclude_docs: |
  *.sh
  *.py
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
  - admonition
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]
