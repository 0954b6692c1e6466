site_name: graspopt
site_description: Stability analysis and optimization of planar grasps with finger springs (CasADi + IPOPT)
docs_dir: docs
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Conventions and corrected formulas: conventions.md
  - Problem files and the command line: problem_files.md
  - The optimizer: optimizer.md
  - Performance and tuning log: performance.md
  - Analysis and sensitivities: analysis.md
  - Batch studies: batch.md
  - Figures: figures.md
  - Robust design: robust.md
  - Wrench-space quality: quality.md
  - Architecture: architecture.md
  - API reference:
      - Overview: reference/index.md
      - Contacts and mechanics: reference/mechanics.md
      - Shapes: reference/shapes.md
      - Problems and problem files: reference/problem.md
      - Optimizer, results, certificate: reference/optimize.md
      - Analysis and sensitivities: reference/analysis.md
      - Rolling against sliding: reference/compare.md
      - Studies: reference/studies.md
      - Figures: reference/plot.md
      - Conventions: reference/conventions.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # graspopt's docstrings name grouped parameters ("px, py: ...") and rely on annotations in the
            # signature; these two checks would flag that style, every other warning fails the strict build.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
validation:
  links:
    not_found: warn
    anchors: warn
