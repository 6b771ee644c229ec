site_name: jaxnav
site_description: TAO-TD3, TD3 and SAC for UAV navigation among irregular obstacles, end-to-end in JAX
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - Environment card: env_card.md
  - Environment: environment.md
  - Training: training.md
  - Evaluation: evaluation.md
  - Performance: performance.md
  - Reproduction: reproduction.md
  - Report: results/REPORT.md
  - API reference: api.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false  # most parameters are typed by annotation, not in the docstring
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
